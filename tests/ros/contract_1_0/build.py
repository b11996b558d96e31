"""The 1.0 interface package (``tests/ros/contract_1_0/msgs_spec/ift_ros_msgs``, the interface files of contract
1.0) built with ``rosidl_generate_interfaces`` into a prefix of its own under the checkout's ``build/``, and the
environment of a process that imports it instead of the venv's 1.1 ``ift_ros_msgs``.

The build generates only what the 1.0 stage needs (the package's ``CMakeLists.txt`` says which generators run) and
compiles it unoptimised in unity batches: about 25 s on an idle 2-core machine, 45 s on a loaded one. It runs once,
from clean: a stamp of the interface files' hash says the prefix is whole, and a lock lets one test process build
while the others wait.
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[2]
SPEC = HERE / "msgs_spec" / "ift_ros_msgs"
WORK = REPO / "build" / "ift_ros_msgs_1_0"
PREFIX = WORK / "prefix"
SITE = PREFIX / os.path.relpath(sysconfig.get_path("purelib"), sys.prefix)


def _digest() -> str:
    h = hashlib.sha256(sys.prefix.encode())
    for f in sorted(p for p in SPEC.rglob("*") if p.is_file()):
        h.update(str(f.relative_to(SPEC)).encode() + f.read_bytes())
    return h.hexdigest()


def prefix() -> Path:
    """The prefix the 1.0 package is installed in, built first when it is not (or not whole).

    Raises
    ------
    RuntimeError
        With the end of the build's log, when cmake fails.
    """
    WORK.mkdir(parents=True, exist_ok=True)
    stamp = WORK / "stamp"
    with open(WORK / "lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        want = _digest()
        if stamp.exists() and stamp.read_text() == want and (SITE / "ift_ros_msgs" / "__init__.py").exists():
            return PREFIX
        stamp.unlink(missing_ok=True)
        bdir = WORK / "cmake"
        # A clean build: the prefix holds what this recipe installs and nothing of another one.
        shutil.rmtree(bdir, ignore_errors=True)
        shutil.rmtree(PREFIX, ignore_errors=True)
        env = dict(os.environ, AMENT_PREFIX_PATH=sys.prefix, CMAKE_PREFIX_PATH=sys.prefix)
        steps = [
            [
                "cmake",
                "-S",
                str(SPEC),
                "-B",
                str(bdir),
                *(["-G", "Ninja"] if shutil.which("ninja") else []),
                # Unoptimised test code compiles in about half the time; NDEBUG keeps the asserts of the
                # generated code out, as in a release build.
                "-DCMAKE_BUILD_TYPE=",
                "-DCMAKE_C_FLAGS=-O0 -DNDEBUG",
                "-DCMAKE_CXX_FLAGS=-O0 -DNDEBUG",
                f"-DCMAKE_INSTALL_PREFIX={PREFIX}",
                f"-DCMAKE_PREFIX_PATH={sys.prefix}",
                f"-DPython3_EXECUTABLE={sys.executable}",
                "-DPython3_FIND_VIRTUALENV=ONLY",
                f"-DPYTHON_INSTALL_DIR={SITE.relative_to(PREFIX)}",
                "-DBUILD_TESTING=OFF",
                f"-DCMAKE_INSTALL_RPATH={PREFIX / 'lib'}",
                "-Wno-dev",
                "--log-level=WARNING",
            ],
            ["cmake", "--build", str(bdir), "--parallel", str(os.cpu_count() or 2)],
            ["cmake", "--install", str(bdir)],
        ]
        for step in steps:
            done = subprocess.run(step, env=env, capture_output=True, text=True)
            if done.returncode:
                raise RuntimeError(f"building the 1.0 ift_ros_msgs: {' '.join(step[:3])}: {done.stdout[-3000:]}")
        stamp.write_text(want)
    return PREFIX


def env(base: dict[str, str]) -> dict[str, str]:
    """``base`` (a graph process's environment) for a process that imports the 1.0 ``ift_ros_msgs``: its site
    directory first on ``PYTHONPATH``, its libraries first on ``LD_LIBRARY_PATH`` (the generated libraries find
    each other through it before their run path), with the wheels' own library directories after them and their
    bootstrap (which would order the path itself) marked done."""
    lib = prefix() / "lib"
    site = Path(sysconfig.get_path("purelib"))
    wheels = [str(Path(sys.prefix) / "lib"), *sorted(str(p) for p in site.glob("ros_*.libs"))]
    return dict(
        base,
        PYTHONPATH=os.pathsep.join([str(SITE), base.get("PYTHONPATH", "")]).rstrip(os.pathsep),
        LD_LIBRARY_PATH=os.pathsep.join([str(lib), *wheels, base.get("LD_LIBRARY_PATH", "")]).rstrip(os.pathsep),
        _ROS_WHEELS_BOOTSTRAP_COMPLETE="1",
    )
