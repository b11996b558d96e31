"""The ROS 2 testbed: thin node adapters over :mod:`ift_ros.core`.

Nodes (names fixed): ``/stage`` (:mod:`.stage`), ``/controller`` (:mod:`.controller`), ``/orchestrator``
(:mod:`.orchestrator`) and ``/tuner`` (:mod:`.tuner`). :mod:`.convert` is the one module that maps core data to and
from ``ift_ros_msgs``; :mod:`.launcher` starts the graph, :mod:`.client` calls ``/tuner/tune``.

Importing this package does not import rclpy; its submodules that define nodes do. It points this process at the
project's Fast DDS profile (:func:`ift_ros.ros_env.ensure_fastdds_profile`) unless one is configured, which must
happen before ``rclpy.init``.
"""

from ift_ros.ros_env import ensure_fastdds_profile

ensure_fastdds_profile()
