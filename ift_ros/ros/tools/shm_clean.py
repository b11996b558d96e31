"""Fast DDS shared-memory files that no live process holds, removed (what ``fastdds shm clean`` does).

A process that is SIGKILLed leaves its Fast DDS shared-memory ports and segments in ``/dev/shm``. A node restarted
at once gets the dead one's participant id and opens the dead one's port, as the dead one left it. Seen in
``scripts/stress`` (session 8, with a busy core): after the stage was killed and restarted, its port's segment file
was gone (only ``fastrtps_port7003_el`` left, held by the new stage), so no participant created afterwards could
discover it (a test's client looked for ``/stage/set_parameters`` for 6 minutes); Fast DDS issue 5737 reports the
same files, and issue 6117 a port mutex broken after a 2 s timeout under load. So the launcher removes the
zombie files before it starts its nodes and before it restarts one.

Every port or segment has a lock file (``_el``, or ``_sl``) that its owner holds with ``flock`` while it lives;
one that nobody holds marks a zombie: it is removed with its segment (and, for a port, its ``sem.*_mutex``).
Pure Python: no ``rclpy``.
"""

from __future__ import annotations

import fcntl
import os
import re
from pathlib import Path

SHM_DIR = Path("/dev/shm")
_LOCK_FILE = re.compile(r"^(?:fastrtps|fastdds)_(?:port\d{1,5}|[0-9a-f]{16})_(?:el|sl)$")


def _held(lock_file: Path) -> bool:
    """Whether a live process holds ``lock_file`` (a ``flock`` we cannot take); a file gone meanwhile is not."""
    try:
        fd = os.open(lock_file, os.O_RDONLY)
    except FileNotFoundError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)  # releases the lock, if taken
    return False


def zombies(shm_dir: Path = SHM_DIR) -> list[Path]:
    """The Fast DDS lock files in ``shm_dir`` that no live process holds."""
    try:
        names = sorted(os.listdir(shm_dir))
    except FileNotFoundError:
        return []
    return [shm_dir / n for n in names if _LOCK_FILE.match(n) and not _held(shm_dir / n)]


def clean_zombies(shm_dir: Path = SHM_DIR) -> int:
    """Remove every zombie port or segment in ``shm_dir`` (its lock file, its segment and, for a port, its mutex);
    returns how many. Files that vanish meanwhile (another cleaner, their owner) are skipped."""
    removed = 0
    for lock_file in zombies(shm_dir):
        base = lock_file.name[: -len("_el")]
        files = [lock_file, shm_dir / base]
        if "_port" in base:
            files.append(shm_dir / f"sem.{base}_mutex")
        for f in files:
            f.unlink(missing_ok=True)
        removed += 1
    return removed
