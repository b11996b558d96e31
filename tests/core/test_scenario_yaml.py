"""The scenario loader's YAML floats: YAML 1.2's ``4.42e9`` and ``.5`` are numbers, text that only looks like the
start of one stays text."""

from __future__ import annotations

import pytest

from ift_ros.core.scenario import safe_load


@pytest.mark.parametrize(
    ("text", "value"),
    [("4.42e9", 4.42e9), ("9.0e6", 9.0e6), (".5", 0.5), (".5e3", 500.0), ("-1.5", -1.5), ("1_000.5", 1000.5)],
)
def test_yaml_1_2_floats_are_numbers(text: str, value: float) -> None:
    assert safe_load(f"x: {text}") == {"x": value}


@pytest.mark.parametrize("text", ["._", "._5", ".e3", "."])
def test_a_dot_without_a_digit_after_it_is_text(text: str) -> None:
    """PyYAML's own rule needs a digit after a leading dot; text such as ``._`` is a string, not a failed float."""
    assert safe_load(f"x: {text}") == {"x": text}
