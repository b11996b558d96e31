"""The five nodes of the graph, one module each, and what only they use.

``/stage`` (:mod:`.stage`, with :mod:`.stage_runner`, :mod:`.stage_experiments`, :mod:`.stage_request` and
:mod:`.lockstep`), ``/controller`` (:mod:`.controller`, with :mod:`.controller_lock`, :mod:`.controller_loop`,
:mod:`.controller_words` and :mod:`.controller_state`), ``/orchestrator`` (:mod:`.orchestrator`, with
:mod:`.stage_client`), ``/tuner`` (:mod:`.tuner`, with :mod:`.graph_rig`, :mod:`.controller_claim`,
:mod:`.realisations`, :mod:`.campaign_action`, :mod:`.campaign_bag`, :mod:`.campaign_feed`, :mod:`.tuner_preflight`,
:mod:`.tuner_answer`, :mod:`.tuning_parameters`, :mod:`.controller_changes` and :mod:`.tuner_view`) and
``/recorder`` (:mod:`.recorder`, with :mod:`.recorder_arrivals`); :mod:`.graph` runs several in one process. Each
node module has a ``main(args=None)`` run as ``python -m ift_ros.ros.nodes.<node>``. Nodes are thin adapters: the
computation is :mod:`ift_ros.core`'s, the mapping to messages :mod:`ift_ros.ros.convert`'s, the serving and calling
:mod:`ift_ros.ros.runtime`'s.
"""
