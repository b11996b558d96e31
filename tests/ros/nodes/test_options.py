"""ift_ros.ros.nodes.options: the nodes' options classes import no rclpy, docs/settings.md names each, and a node
declares its parameters from its class (the recorder's, read back from a real node)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from ift_ros.core.declare import declared
from ift_ros.errors import InvalidParameterError
from ift_ros.ros.nodes.options import NODE_OPTIONS, RecorderOptions, StageOptions

ROOT = Path(__file__).resolve().parents[3]
NODES = ("stage", "controller", "orchestrator", "tuner", "recorder")


def test_the_options_import_no_rclpy() -> None:
    code = "import sys, ift_ros.ros.nodes.options; print('rclpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60.0)
    assert out.stdout.strip() == "False"


def test_the_settings_doc_names_every_options_class() -> None:
    text = (ROOT / "docs" / "settings.md").read_text()
    assert [c.__name__ for c in NODE_OPTIONS if f"`{c.__name__}`" not in text] == []


def test_a_class_validates_itself_naming_the_field() -> None:
    assert StageOptions().loop_mode == "embedded"
    with pytest.raises(InvalidParameterError, match="loop_mode='async' is invalid: must be one of"):
        StageOptions(loop_mode="async")
    with pytest.raises(InvalidParameterError, match="telemetry_batch=0 is invalid"):
        StageOptions(telemetry_batch=0)


@pytest.mark.ros
def test_the_recorder_declares_its_options(ros_context: Any, tmp_path: Path) -> None:
    from rclpy.parameter import Parameter

    from ift_ros.ros.nodes.recorder import RecorderNode

    node = RecorderNode(context=ros_context, parameter_overrides=[Parameter("bags_dir", value=str(tmp_path))])
    try:
        names = [d.name for d in declared(RecorderOptions)]
        bags, compression, period, queue = node.describe_parameters(
            ["bags_dir", "compression", "discovery_period_s", "queue_size"]
        )
        assert bags.read_only and period.read_only and queue.read_only and not compression.read_only
        assert compression.additional_constraints == "one of: zstd | lz4 | none"
        assert period.description == "how often the graph is searched for new topics, s, in [0.001, 60]"
        assert (queue.integer_range[0].from_value, queue.integer_range[0].to_value) == (1, 10_000_000)
        assert node.get_parameter("exclude").value == ["/rosout", "/diagnostics", *(f"/{n}/alive" for n in NODES)]
        assert set(names) <= set(node.list_parameters([], 0).names)
        (refused,) = node.set_parameters([Parameter("compression", value="rar")])
        assert not refused.successful and "compression='rar' is invalid" in refused.reason
        assert node.set_parameters([Parameter("compression", value="lz4")])[0].successful
        assert node._options.current.compression == "lz4"
    finally:
        node.destroy_node()
