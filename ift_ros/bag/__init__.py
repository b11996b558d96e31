"""Campaign bags in rosbag2's own layout (``<name>_0.mcap`` + ``metadata.yaml``), written from serialized CDR.

Pure Python: no rclpy. The recorder node hands serialized messages to :class:`~ift_ros.bag.writer.BagWriter`;
replay, retune and report read bags with :mod:`ift_ros.bag.reader`.
"""
