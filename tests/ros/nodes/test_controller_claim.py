"""A campaign's claim of /controller on stand-ins: the calls it makes (hand-written parameter lists), what it does
when the controller is gone or restarted, and a refusal named."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import pytest
from rclpy.parameter import parameter_value_to_python

from ift_ros.core.tune.ift import SensitivityBound
from ift_ros.ros.errors import ControllerRefusedError
from ift_ros.ros.nodes.controller_claim import ControllerClaim
from ift_ros.ros.runtime import INSTANCE

pytestmark = pytest.mark.ros


class _Caller:
    def __init__(self, successful: bool = True) -> None:
        self.sent: list[tuple[dict[str, Any], float]] = []
        self.successful = successful

    def call(self, _client: Any, req: Any, timeout_s: float, *, peer: Any) -> Any:
        self.sent.append(({p.name: parameter_value_to_python(p.value) for p in req.parameters}, timeout_s))
        return SimpleNamespace(result=SimpleNamespace(successful=self.successful, reason="not now"))


class _Peer:
    def __init__(self) -> None:
        self.instance, self.gone = "c1", False

    def current(self) -> str:
        return self.instance


def _claim(caller: _Caller, peer: _Peer) -> ControllerClaim:
    return ControllerClaim(caller, object(), peer)  # type: ignore[arg-type]


def test_a_claim_names_the_campaign_its_owner_and_its_bound_and_a_release_clears_them() -> None:
    caller, peer = _Caller(), _Peer()
    claim = _claim(caller, peer)
    claim.release(timeout_s=1.0)  # no campaign holds it: no call
    claim.claim("c-001", SensitivityBound(7.5), 0.25, timeout_s=3.0)
    assert (claim.campaign_id, claim.instance) == ("c-001", "c1")
    values, timeout_s = caller.sent[0]
    assert timeout_s == 3.0
    assert (values["campaign.id"], values["campaign.owner"], values["campaign.epsilon_db"]) == ("c-001", INSTANCE, 0.25)
    assert values["campaign.sb_db"] == 7.5
    claim.release(timeout_s=2.0)
    values, timeout_s = caller.sent[1]
    assert (values["campaign.id"], values["campaign.owner"], timeout_s) == ("", "", 2.0)
    assert claim.campaign_id == "" and len(caller.sent) == 2


def test_a_gone_controller_is_let_go_without_a_call_and_a_restarted_one_is_claimed_again() -> None:
    caller, peer = _Caller(), _Peer()
    claim = _claim(caller, peer)
    claim.claim("c-001", SensitivityBound(7.5), 0.25, timeout_s=3.0)
    assert not claim.restarted() and not claim.lost()
    peer.instance = "c2"
    assert claim.lost() and claim.restarted() and claim.instance == "c2"
    assert not claim.restarted() and not claim.lost()  # it holds the new instance now
    claim.renew(timeout_s=4.0)
    assert caller.sent[1] == (caller.sent[0][0], 4.0)  # the same claim, once more
    peer.gone = True
    assert claim.lost()
    claim.release(timeout_s=1.0)
    assert claim.campaign_id == "" and len(caller.sent) == 2 and not claim.lost()


def test_a_refused_claim_names_the_campaign_and_holds_nothing() -> None:
    claim = _claim(_Caller(successful=False), _Peer())
    with pytest.raises(ControllerRefusedError, match=r"refused campaign.id='c-001': not now"):
        claim.claim("c-001", None, 0.0, timeout_s=1.0)
    assert claim.campaign_id == "" and not claim.restarted()
