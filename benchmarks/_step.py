"""A peer's timing driver kept alive in ``--step`` mode (shared by peers.py and maps.py).

The driver waits for a line on stdin before each run and prints one JSON line per run, so the
caller can interleave the peer's runs with its own (A B A B) while both processes stay warm."""

from __future__ import annotations

import subprocess


class StepDriver:
    """``command`` (which must include the driver's ``--step`` flag) started once; :meth:`next_line`
    runs it once and returns its JSON line (other output lines are skipped)."""

    def __init__(self, command: list[str], name: str):
        self.name = name
        self.proc = subprocess.Popen(
            command,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
            bufsize=1,
        )

    def next_line(self) -> str:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write("\n")
        self.proc.stdin.flush()
        while True:
            line = self.proc.stdout.readline()
            if not line:
                raise RuntimeError(f"{self.name}'s driver stopped (exit {self.proc.wait(timeout=10)})")
            if line.startswith("{"):
                return line

    def close(self) -> None:
        """Close its stdin (it stops after the run in progress) and wait; kill it after 30 s."""
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
