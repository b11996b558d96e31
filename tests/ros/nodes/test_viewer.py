"""The viewer node refuses a bad setting by name at start-up and keeps its settings fixed while it runs."""

from __future__ import annotations

from typing import Any

import pytest
from rclpy.parameter import Parameter

from ift_ros.errors import InvalidParameterError
from ift_ros.ros.nodes.viewer import ViewerNode

pytestmark = pytest.mark.ros


@pytest.mark.parametrize(
    ("name", "value"), [("port", -1), ("port", 70000), ("telemetry_hz", 0.0), ("queue_size", 0), ("backlog", 0)]
)
def test_a_bad_setting_is_refused_by_name(ros_context: Any, name: str, value: Any) -> None:
    with pytest.raises(InvalidParameterError, match=name):
        ViewerNode(context=ros_context, parameter_overrides=[Parameter(name, value=value)])


def test_its_settings_are_fixed_while_it_serves(ros_context: Any) -> None:
    node = ViewerNode(context=ros_context, parameter_overrides=[Parameter("port", value=0)])
    try:
        result = node.set_parameters([Parameter("telemetry_hz", value=5.0)])[0]
        assert not result.successful and "read-only parameter: telemetry_hz" in result.reason
        assert node.get_parameter("telemetry_hz").value == 20.0
    finally:
        node.destroy_node()


def test_a_taken_port_is_refused_by_name(ros_context: Any) -> None:
    first = ViewerNode(context=ros_context, parameter_overrides=[Parameter("port", value=0)])
    try:
        taken = first.server.port
        with pytest.raises(InvalidParameterError, match=f"127.0.0.1:{taken}' is invalid: cannot serve there"):
            ViewerNode(context=ros_context, parameter_overrides=[Parameter("port", value=taken)])
    finally:
        first.destroy_node()


def test_a_full_queue_drops_and_counts_and_the_publisher_goes_on(ros_context: Any) -> None:
    """The queue to the server holds one message and its reader is stopped: of 8 progress messages (within the
    topic's history of 10) one waits, the other 7 are dropped and counted, and every publish returns at once."""
    import threading
    import time

    from ift_ros_msgs.msg import TuningProgress
    from rclpy.executors import SingleThreadedExecutor

    from ift_ros.ros.runtime.qos import STREAM
    from ift_ros.testing.graphs import wait_until

    viewer = ViewerNode(
        context=ros_context, parameter_overrides=[Parameter("port", value=0), Parameter("queue_size", value=1)]
    )
    viewer._stop.set()  # the server's side reads nothing from the queue
    viewer._thread.join(2.0)
    pub_node = rclpy_node(ros_context)
    pub = pub_node.create_publisher(TuningProgress, "tuner/progress", STREAM)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(viewer)
    spin = threading.Thread(target=executor.spin, daemon=True)
    spin.start()
    try:
        assert wait_until(lambda: pub.get_subscription_count() > 0, 10.0)
        t0 = time.perf_counter()
        for i in range(8):
            pub.publish(TuningProgress(iteration=i))
        publish_s = time.perf_counter() - t0
        assert wait_until(lambda: viewer.received == 8, 10.0), viewer.received
        assert (viewer.dropped, viewer._queue.qsize(), viewer.logged) == (7, 1, 0)
        assert publish_s < 1.0, publish_s  # measured: a few ms
    finally:
        executor.shutdown(timeout_sec=2.0)
        pub_node.destroy_node()
        viewer.destroy_node()


def rclpy_node(context: Any) -> Any:
    import rclpy

    return rclpy.create_node("viewer_test_publisher", context=context)


def test_it_reads_the_telemetry_best_effort_and_the_rest_as_published(ros_context: Any) -> None:
    """The graph's view of the viewer's subscriptions (``get_subscriptions_info_by_topic``): telemetry best effort,
    so that the stage's writer neither waits for nor repairs a display; traces and progress reliable."""
    from rclpy.qos import ReliabilityPolicy

    from ift_ros.testing.graphs import wait_until

    viewer = ViewerNode(context=ros_context, parameter_overrides=[Parameter("port", value=0)])
    try:

        def reliability(topic: str) -> list[Any]:
            return [i.qos_profile.reliability for i in viewer.get_subscriptions_info_by_topic(topic)]

        assert wait_until(lambda: reliability("/stage/telemetry") != [], 5.0)
        assert reliability("/stage/telemetry") == [ReliabilityPolicy.BEST_EFFORT]
        assert reliability("/stage/trace") == [ReliabilityPolicy.RELIABLE]
        assert reliability("/tuner/progress") == [ReliabilityPolicy.RELIABLE]
    finally:
        viewer.destroy_node()
