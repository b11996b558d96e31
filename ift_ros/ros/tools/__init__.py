"""What users run against the graph or its bags: not nodes, and no node imports them.

:mod:`.launcher` starts the graph (``scripts/launch.py``, its command line :mod:`.launch_cli`), :mod:`.client` asks
``/tuner`` for campaigns (``ift-ros tune``; with :mod:`.stage_wait`, :mod:`.campaign_send` and :mod:`.campaign_goal`),
:mod:`.discovery` sets how far DDS discovery reaches, :mod:`.replay` re-publishes a bag, :mod:`.bag_campaign` reads a
campaign back from its bag and re-tunes it (``ift-ros retune``, ``ift-ros report``), :mod:`.bag_cli` is ``ift-ros
bag``, :mod:`.demo` is ``scripts/demo``, :mod:`.params_file` reads ``--params-file`` YAML, and :mod:`.hosts` emulates
two hosts in network namespaces.
"""
