"""A stall of this process, made on purpose (tests/link/test_link_clock.py,
tests/executor/test_executor_stall.py)."""

from __future__ import annotations

import sys
import time


def hold_the_interpreter(wall_s: float) -> None:
    """Stop every other thread of this process for ``wall_s`` [s], as a long garbage
    collection does: keep the interpreter lock without a switch (an accelerated sitl_mock in
    this process stops with them)."""
    old = sys.getswitchinterval()
    sys.setswitchinterval(30.0)
    try:
        end = time.monotonic() + wall_s
        while time.monotonic() < end:
            pass
    finally:
        sys.setswitchinterval(old)
