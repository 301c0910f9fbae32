"""A ``socplan`` command whose reader closes the pipe (``socplan ... | head``) stops quietly:
no traceback, exit code 141 (128 + SIGPIPE, what a shell reports for such a command)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_a_closed_pipe_ends_the_command_without_a_traceback() -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("SOCPLAN_")}
    env["PYTHONPATH"] = str(ROOT)
    proc = subprocess.Popen(
        [sys.executable, "-m", "api", "cell", "show", "ecker2015_5ah", "--json"],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert proc.stdout is not None
    proc.stdout.close()  # before the command has written anything: its first write fails
    _, err = proc.communicate(timeout=60)
    assert "Traceback" not in err and "BrokenPipeError" not in err, err
    assert proc.returncode == 141, err
