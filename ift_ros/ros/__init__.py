"""The ROS 2 testbed: thin node adapters over :mod:`ift_ros.core`.

The nodes (:mod:`.nodes`): ``/stage``, ``/controller``, ``/orchestrator``, ``/tuner`` and ``/recorder``; what they
share (:mod:`.runtime`); what users run (:mod:`.tools`: the launcher, the client, replay, the bag tools).
:mod:`.convert` is the one module that maps core data to and from ``ift_ros_msgs``, :mod:`.params` maps controller
parameters to ROS parameters and :mod:`.names` names under a namespace.

Importing this package does not import rclpy; its submodules that define nodes do. It points this process at the
project's Fast DDS profile (:func:`ift_ros.ros_env.ensure_fastdds_profile`) unless one is configured, which must
happen before ``rclpy.init``.
"""

from ift_ros.ros_env import ensure_fastdds_profile

ensure_fastdds_profile()
