"""Which stage contract versions a caller of 1.1 drives (``ift_ros.ros.contract.refusal``), written out by hand."""

from __future__ import annotations

import pytest

from ift_ros.ros.contract import refusal


@pytest.mark.parametrize("version", ["1.1", "1.2", "1.10"])
def test_1_1_and_later_minor_versions_are_driven(version: str) -> None:
    assert refusal(version) == ""


@pytest.mark.parametrize(
    ("version", "stated", "says"),
    [
        ("1.0", True, "'1.0' (contract_version); this caller speaks 1.1 and drives 1.1 to 1.x only: a stage built"),
        ("1.0", False, "'1.0' (it declares no contract_version); this caller speaks 1.1 and drives 1.1 to 1.x only"),
        ("2.0", True, "'2.0' (contract_version); this caller speaks 1.1 and drives 1.x only"),
        ("0.9", True, "'0.9' (contract_version); this caller speaks 1.1 and drives 1.x only"),
        ("one", True, "'one' (contract_version); this caller speaks 1.1 and drives 1.x only"),
    ],
)
def test_others_are_refused_naming_both_versions(version: str, stated: bool, says: str) -> None:
    assert says in refusal(version, stated=stated)


def test_a_caller_of_another_oldest_version_drives_from_it() -> None:
    assert refusal("1.0", own="1.1", oldest="1.0") == ""
    assert "drives 1.2 to 1.x only" in refusal("1.1", own="1.3", oldest="1.2")
