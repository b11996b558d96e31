"""The Foxglove protocol client of ``scripts/foxglove_client`` (node, ``@foxglove/ws-protocol``) as a subprocess:
connected to the live view, subscribed to every advertised channel, decoding every message with its schema."""

from __future__ import annotations

import json
import shutil
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

CLIENT_DIR = Path(__file__).resolve().parents[2] / "scripts" / "foxglove_client"


def client_missing() -> str:
    """Why the client cannot run ("" when it can): node absent, or ``scripts/setup`` has not installed it."""
    if shutil.which("node") is None:
        return "node is not installed"
    if not (CLIENT_DIR / "node_modules" / "@foxglove" / "ws-protocol").is_dir():
        return f"{CLIENT_DIR}/node_modules missing: run scripts/setup"
    return ""


class ViewClient:
    """``node client.mjs URL OUT`` (``stall``: it stops reading once subscribed); :meth:`stop` returns what it saw.

    Raises
    ------
    AssertionError
        If it has not subscribed within ``timeout_s``.
    """

    def __init__(self, url: str, out: Path, *, stall: bool = False, timeout_s: float = 30.0) -> None:
        self.out = out
        self.proc = subprocess.Popen(
            ["node", str(CLIENT_DIR / "client.mjs"), url, str(out), *(["--stall"] if stall else [])],
            cwd=CLIENT_DIR,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        if not self.wait_for_line("subscribed", timeout_s):
            self.proc.kill()
            raise AssertionError(f"the Foxglove client did not subscribe to {url}:\n" + "\n".join(self.lines))

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def wait_for_line(self, text: str, timeout_s: float) -> str:
        """Wait until a line contains ``text``; returns it ("" on timeout)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for line in list(self.lines):
                if text in line:
                    return line
            time.sleep(0.02)
        return ""

    def stop(self, timeout_s: float = 10.0) -> dict[str, Any]:
        """Stop it (SIGTERM) and return what it wrote: ``topics`` (per channel: schema, counts, decode errors) and
        ``progress`` (each decoded ``/tuner/progress``)."""
        self.proc.terminate()
        try:
            self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            raise
        self._reader.join(2.0)
        seen: dict[str, Any] = json.loads(self.out.read_text())
        return seen
