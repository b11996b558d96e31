"""Where the recorder puts a bag: the checkout's ``bags/`` by default, a plain name under it, an explicit absolute
path as given; a name with a path in it, a relative explicit path or a non-empty directory refused."""

from __future__ import annotations

from pathlib import Path

import pytest

import ift_ros
from ift_ros.errors import BagError
from ift_ros.ros.nodes.recorder import DEFAULT_BAGS_DIR, bag_directory


def test_the_default_is_the_checkouts_bags_folder() -> None:
    """The folder above the package holds ``pyproject.toml`` in a checkout: its ``bags/``, whatever the working
    directory."""
    checkout = Path(ift_ros.__file__).resolve().parent.parent
    assert (checkout / "pyproject.toml").is_file()
    assert checkout / "bags" == DEFAULT_BAGS_DIR


def test_a_plain_name_goes_under_the_folder_and_an_explicit_path_as_given(tmp_path: Path) -> None:
    assert bag_directory(tmp_path, "run_1", "") == tmp_path / "run_1"
    assert bag_directory(tmp_path, "ignored", str(tmp_path / "elsewhere")) == tmp_path / "elsewhere"


@pytest.mark.parametrize(
    ("name", "path", "why"), [("a/b", "", "no path"), ("..", "", "no path"), ("x", "rel", "absolute")]
)
def test_a_name_with_a_path_or_a_relative_path_is_refused(tmp_path: Path, name: str, path: str, why: str) -> None:
    with pytest.raises(BagError, match=why):
        bag_directory(tmp_path, name, path)


def test_a_directory_that_holds_files_is_refused(tmp_path: Path) -> None:
    (tmp_path / "run_1").mkdir()
    (tmp_path / "run_1" / "x").write_text("")
    with pytest.raises(BagError, match="not empty"):
        bag_directory(tmp_path, "run_1", "")
