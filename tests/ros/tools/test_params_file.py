"""ROS 2 parameter files: ``launch.py --params-file`` checks a file (line and reason for what it refuses) and every
node reads it; ``ift-ros tune --save-params`` writes the controller in force as ``ros2 param dump`` does, and a
graph launched with that file runs that controller."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from ift_ros.ros.tools.params_file import ParamsFileError, check_params_file, dump_params, read_params_file
from ift_ros.testing.domains import fresh_domain_id
from ift_ros.testing.graphs import LAUNCH, cli_tune, graph_env, launched

pytestmark = pytest.mark.ros

DUMP = """\
/controller:
  ros__parameters:
    ff_acc: 0.5
    ff_vel: 0.25
    kp: 8000000.0
    notch_fz_hz: []
    safety:
      check_bound: true
      sb_db: 9.5
    scenario: mass_damper
    use_sim_time: false
/**:
  ros__parameters:
    use_sim_time: false
"""


def _file(tmp_path: Path, text: str) -> Path:
    f = tmp_path / "params.yaml"
    f.write_text(text)
    return f


def test_a_dump_is_read_with_dotted_names_and_lines(tmp_path: Path) -> None:
    entries = {(e.node, e.name): (e.value, e.line) for e in check_params_file(_file(tmp_path, DUMP))}
    assert entries[("controller", "kp")] == (8.0e6, 5)
    assert entries[("controller", "safety.sb_db")] == (9.5, 9)
    assert entries[("controller", "notch_fz_hz")] == ([], 6)
    assert entries[("**", "use_sim_time")] == (False, 14)


def test_dump_params_writes_what_check_reads_back(tmp_path: Path) -> None:
    values = {"kp": 1.2e7, "safety.sb_db": 9.0, "notch_fz_hz": [1200.0], "ripple_enabled": False}
    f = _file(tmp_path, dump_params("controller", values))
    assert {e.name: e.value for e in check_params_file(f)} == values
    assert f.read_text().startswith("/controller:\n  ros__parameters:\n")


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("/controller:\n  ros__parameters:\n    kp: 9.0e6\n", ":3: kp: '9.0e6' is string; /controller's kp is double"),
        ("/controller:\n  ros__parameters:\n    kp: 8000000\n", ":3: kp: 8000000 is integer"),
        ("/controller:\n  ros__parameters:\n    kq: 1.0\n", ":3: kq: /controller has no such parameter"),
        ("/controller:\n  ros__parameters:\n    campaign:\n      id: x-001\n", ":4: campaign.id: is set by the tuner"),
        ("/conroller:\n  ros__parameters:\n    kp: 1.0\n", ":1: '/conroller' is not a node of the graph"),
        ("/controller:\n  kp: 1.0\n", ":1: /controller: must hold exactly one key, ros__parameters"),
        ("/controller:\n  ros__parameters: [1, 2]\n", ":2: ros__parameters must be a mapping"),
        ("/controller:\n  ros__parameters:\n    kp: [1.0, 2\n", ":4: not YAML"),
        ("- kp\n", "a parameter file is a mapping of node names"),
    ],
)
def test_a_bad_file_is_refused_with_the_line_and_the_reason(tmp_path: Path, text: str, says: str) -> None:
    with pytest.raises(ParamsFileError) as err:
        check_params_file(_file(tmp_path, text))
    assert says in str(err.value), str(err.value)


def test_launch_refuses_a_bad_file_before_starting_anything(tmp_path: Path) -> None:
    f = _file(tmp_path, "/controller:\n  ros__parameters:\n    kp: 9.0e6\n")
    domain = fresh_domain_id()
    run = subprocess.run(
        [sys.executable, str(LAUNCH), "--domain-id", str(domain), "--params-file", str(f), "--no-record"],
        env=graph_env(domain),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 2 and f"--params-file refused: {f}:3: kp" in run.stderr, run.stderr
    assert "started" not in run.stdout


def test_launch_refuses_a_file_for_another_scenario(tmp_path: Path) -> None:
    f = _file(tmp_path, DUMP)
    with pytest.raises(ParamsFileError, match="the file says 'mass_damper', the launch 'wafer_stage'"):
        check_params_file(f, scenario="wafer_stage")
    assert check_params_file(f, scenario="mass_damper")  # the launch's own scenario is fine


def test_a_tuned_controller_is_kept_and_launched_again(tmp_path: Path) -> None:
    saved = tmp_path / "tuned.yaml"
    bags = tmp_path / "bags"
    domain = fresh_domain_id()
    with launched(domain, "--scenario", "mass_damper", "--bags-dir", str(bags)):
        code, res, out = cli_tune(
            domain, "--mode", "feedforward", "--iterations", "2", "--save-params", str(saved), tmp=tmp_path
        )
    assert code == 0 and res["success"], out
    values = {e.name: e.value for e in read_params_file(saved)}
    assert [values["ff_acc"], values["ff_vel"]] == res["final_parameters"]
    assert "campaign.id" not in values and values["scenario"] == "mass_damper"
    domain = fresh_domain_id()
    with launched(domain, "--scenario", "mass_damper", "--no-record", "--params-file", str(saved)) as g:
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python

        from ift_ros.ros.tools.client import GraphClient

        with GraphClient(domain_id=g.domain_id) as c:
            names = sorted(values)
            resp = c.call(GetParameters, "controller/get_parameters", GetParameters.Request(names=names), 10.0)
            got = {n: parameter_value_to_python(v) for n, v in zip(names, resp.values, strict=True)}
    assert got == values
