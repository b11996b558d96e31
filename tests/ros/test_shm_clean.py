"""ift_ros.ros.tools.shm_clean: Fast DDS shared-memory files nobody holds are removed, with their segment and a
port's mutex; those a live process holds (flock on the lock file), and every other file, are kept."""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

from ift_ros.ros.tools.shm_clean import clean_zombies, zombies


def _port(d: Path, n: int) -> list[Path]:
    files = [d / f"fastrtps_port{n}", d / f"fastrtps_port{n}_el", d / f"sem.fastrtps_port{n}_mutex"]
    for f in files:
        f.write_bytes(b"x")
    return files


def _segment(d: Path, name: str, lock: str = "_el") -> list[Path]:
    files = [d / name, d / f"{name}{lock}"]
    for f in files:
        f.write_bytes(b"x")
    return files


def test_zombies_go_with_their_segment_and_mutex_and_held_ones_stay(tmp_path: Path) -> None:
    dead_port = _port(tmp_path, 7003)
    live_port = _port(tmp_path, 7004)
    dead_segment = _segment(tmp_path, "fastrtps_0123456789abcdef")
    live_segment = _segment(tmp_path, "fastrtps_fedcba9876543210", lock="_sl")
    other = [tmp_path / "sem.other_mutex", tmp_path / "fastrtps_port7005_el_not_a_lock", tmp_path / "mine"]
    for f in other:
        f.write_bytes(b"x")
    holders = [os.open(p, os.O_RDONLY) for p in (live_port[1], live_segment[1])]
    try:
        for fd in holders:  # as a live Fast DDS participant holds them
            fcntl.flock(fd, fcntl.LOCK_SH)
        assert zombies(tmp_path) == [dead_segment[1], dead_port[1]]
        assert clean_zombies(tmp_path) == 2
        assert not any(f.exists() for f in dead_port + dead_segment)
        assert all(f.exists() for f in live_port + live_segment + other)
        assert clean_zombies(tmp_path) == 0
    finally:
        for fd in holders:
            os.close(fd)
    assert clean_zombies(tmp_path) == 2  # released: zombies now
    assert all(f.exists() for f in other)


def test_a_missing_directory_is_nothing_to_clean(tmp_path: Path) -> None:
    assert zombies(tmp_path / "absent") == [] and clean_zombies(tmp_path / "absent") == 0
