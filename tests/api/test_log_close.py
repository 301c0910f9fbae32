"""A flight log whose file map is still exported is closed without an error (api.logs.read).

pymavlink's DataFlash reader maps the ``.bin`` with ``mmap`` and indexes it through a
memoryview; CI (session 7) once saw ``BufferError: cannot close exported pointers exist`` from
its ``close`` after every message had been read, because a reference cycle still held such a
view. These tests build that state with a real ``mmap`` and a view held by a cycle.
"""

from __future__ import annotations

import gc
import mmap
from pathlib import Path
from typing import Any

import pytest

from api.logs.read import _close


class _Reader:
    """The parts of pymavlink's DFReader_binary that matter here: a file, its map, close()."""

    def __init__(self, path: Path) -> None:
        self.filehandle = path.open("rb")
        self.data_map = mmap.mmap(self.filehandle.fileno(), 0, access=mmap.ACCESS_READ)

    def close(self) -> None:  # as DFReader_binary.close
        self.data_map.close()
        self.filehandle.close()


def _cycle_holding_a_view(reader: _Reader) -> None:
    """A memoryview of the map kept alive only by a reference cycle."""
    a: dict[str, Any] = {"view": memoryview(reader.data_map)}
    b: dict[str, Any] = {"a": a}
    a["b"] = b


def test_an_exported_map_in_a_cycle_is_closed_after_one_collection(tmp_path: Path) -> None:
    path = tmp_path / "00000001.BIN"
    path.write_bytes(bytes(range(256)) * 16)
    reader = _Reader(path)
    gc.disable()  # the cycle must survive until _close (as it did in CI)
    try:
        _cycle_holding_a_view(reader)
        with pytest.raises(BufferError):  # the state CI met: a bare close fails
            reader.data_map.close()
        _close(reader)
    finally:
        gc.enable()
    assert reader.data_map.closed
    assert reader.filehandle.closed


def test_a_map_still_exported_is_left_to_its_last_reference(tmp_path: Path) -> None:
    path = tmp_path / "00000002.BIN"
    path.write_bytes(b"\x00" * 4096)
    reader = _Reader(path)
    view = memoryview(reader.data_map)  # held here: no collection frees it
    _close(reader)  # no error: the messages were read; nothing is lost by not closing
    assert not reader.data_map.closed
    view.release()
    reader.close()
    assert reader.data_map.closed
