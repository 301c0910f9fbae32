"""Read a DataFlash ``.bin`` or a ``.tlog`` into :class:`planner.calibrate.FlightSamples`.

DataFlash (the autopilot's own log, ``logs/*.BIN``): ``BAT`` (Volt, Curr, CurrTot [mAh],
instance 0), ``XKF1`` core 0 (VN, VE, VD [m/s], NED) or else ``GPS`` (Spd, VZ), ``CTUN.Alt``
(height above home [m]); time ``TimeUS``.

``.tlog`` (a ground station's recording): ``SYS_STATUS`` (voltage_battery [mV],
current_battery [cA]), ``BATTERY_STATUS.current_consumed`` [mAh], ``GLOBAL_POSITION_INT``
(relative_alt [mm], vx/vy/vz [cm/s], NED). The tlog's own time stamps are the recording
computer's clock (they run fast against an accelerated simulator), so every message is put on
the vehicle's clock: ``time_boot_ms`` of the surrounding messages that carry it, interpolated
on the recording clock.

Both are resampled onto the battery messages' times.
"""

from __future__ import annotations

import gc
import struct
from pathlib import Path
from typing import Any

import numpy as np

from api.logs.errors import LogError

_TIME_MSGS = ("GLOBAL_POSITION_INT", "SYSTEM_TIME", "ATTITUDE", "VFR_HUD_TIME")


def _open(path: Path) -> Any:
    from pymavlink import mavutil

    try:
        return mavutil.mavlink_connection(str(path), robust_parsing=True)
    except Exception as exc:  # pymavlink raises bare errors on unreadable files
        raise LogError(
            f"{path}: cannot open as a flight log ({type(exc).__name__}: {exc})"
        ) from None


def _close(conn: Any) -> None:
    """Close the log once its messages are read; a failure to close loses nothing read.

    pymavlink's DataFlash reader maps the file (``mmap``) and indexes it through a memoryview.
    When a reference cycle keeps that view alive until the collector runs, ``mmap.close``
    raises ``BufferError`` (seen once in CI, session 7, reading a SITL flight's ``.bin``): the
    collector then runs once and the close is tried again; a map still exported is freed
    with its last reference.
    """
    for obj in (conn, getattr(conn, "filehandle", None), getattr(conn, "f", None)):
        if obj is None or not hasattr(obj, "close"):
            continue
        try:
            obj.close()
        except BufferError:
            gc.collect()
            try:
                obj.close()
            except (BufferError, OSError, AttributeError, TypeError):
                pass
        except (OSError, AttributeError, TypeError):
            pass


def _interp(t: np.ndarray, ts: np.ndarray, x: np.ndarray) -> np.ndarray:
    return np.interp(t, ts, x)


def _finish(path: Path, mass_kg: float, cols: dict[str, np.ndarray]) -> Any:
    from planner.calibrate import FlightSamples
    from planner.errors import ParameterError

    t = cols["t"]
    order = np.argsort(t, kind="stable")
    keep = np.concatenate([[True], np.diff(t[order]) > 0])
    sel = order[keep]
    try:
        return FlightSamples(
            time_s=t[sel],
            voltage_v=cols["v"][sel],
            current_a=cols["i"][sel],
            speed_h_mps=cols["vh"][sel],
            speed_v_mps=cols["vz"][sel],
            alt_m=cols["alt"][sel],
            mass_kg=mass_kg,
            consumed_ah=cols["c"][sel],
            source=str(path),
        )
    except ParameterError as exc:
        raise LogError(f"{path}: {exc}") from None


def read_dataflash(path: Path, mass_kg: float) -> Any:
    """A DataFlash ``.bin`` log (module docstring)."""
    conn = _open(path)
    bat: list[tuple[float, float, float, float]] = []
    kf: list[tuple[float, float, float, float]] = []
    gps: list[tuple[float, float, float]] = []
    alt: list[tuple[float, float]] = []
    try:
        while True:
            m = conn.recv_match(type=["BAT", "XKF1", "GPS", "CTUN"])
            if m is None:
                break
            kind = m.get_type()
            if kind == "BAT" and getattr(m, "Inst", 0) == 0:
                bat.append((m.TimeUS * 1e-6, m.Volt, m.Curr, m.CurrTot))
            elif kind == "XKF1" and getattr(m, "C", 0) == 0:
                kf.append((m.TimeUS * 1e-6, m.VN, m.VE, m.VD))
            elif kind == "GPS" and getattr(m, "I", 0) == 0:
                gps.append((m.TimeUS * 1e-6, m.Spd, m.VZ))
            elif kind == "CTUN":
                alt.append((m.TimeUS * 1e-6, m.Alt))
    except (struct.error, IndexError, KeyError, ValueError, AttributeError) as exc:
        raise LogError(f"{path}: corrupt DataFlash log ({type(exc).__name__}: {exc})") from None
    finally:
        _close(conn)
    if not bat:
        raise LogError(f"{path}: no BAT messages (battery monitor off, or not a DataFlash log)")
    if not alt:
        raise LogError(f"{path}: no CTUN messages (altitude); enable CTUN in LOG_BITMASK")
    b = np.array(bat)
    a = np.array(alt)
    t = b[:, 0]
    if kf:
        k = np.array(kf)
        vh = _interp(t, k[:, 0], np.hypot(k[:, 1], k[:, 2]))
        vz = -_interp(t, k[:, 0], k[:, 3])
    elif gps:
        g = np.array(gps)
        vh = _interp(t, g[:, 0], g[:, 1])
        vz = -_interp(t, g[:, 0], g[:, 2])
    else:
        raise LogError(f"{path}: no velocity (XKF1 or GPS messages)")
    cols = {
        "t": t,
        "v": b[:, 1],
        "i": b[:, 2],
        "c": b[:, 3] / 1000.0,
        "vh": vh,
        "vz": vz,
        "alt": _interp(t, a[:, 0], a[:, 1]),
    }
    return _finish(path, mass_kg, cols)


def read_tlog(path: Path, mass_kg: float) -> Any:
    """A MAVLink ``.tlog`` (module docstring)."""
    conn = _open(path)
    anchors: list[tuple[float, float]] = []  # (recording clock, vehicle clock)
    sys_status: list[tuple[float, float, float]] = []
    consumed: list[tuple[float, float]] = []
    pos: list[tuple[float, float, float, float, float]] = []
    try:
        while True:
            m = conn.recv_match()
            if m is None:
                break
            kind = m.get_type()
            if kind == "BAD_DATA":
                continue
            wall = float(getattr(m, "_timestamp", 0.0))
            if hasattr(m, "time_boot_ms") and kind in _TIME_MSGS:
                anchors.append((wall, m.time_boot_ms * 1e-3))
            if kind == "SYS_STATUS" and m.voltage_battery not in (0, 65535):
                sys_status.append((wall, m.voltage_battery * 1e-3, m.current_battery * 1e-2))
            elif kind == "BATTERY_STATUS" and m.id == 0 and m.current_consumed >= 0:
                consumed.append((wall, m.current_consumed * 1e-3))
            elif kind == "GLOBAL_POSITION_INT":
                pos.append(
                    (
                        m.time_boot_ms * 1e-3,
                        m.relative_alt * 1e-3,
                        m.vx * 1e-2,
                        m.vy * 1e-2,
                        m.vz * 1e-2,
                    )
                )
    except (struct.error, IndexError, KeyError, ValueError, AttributeError) as exc:
        raise LogError(f"{path}: corrupt tlog ({type(exc).__name__}: {exc})") from None
    finally:
        _close(conn)
    if not sys_status:
        raise LogError(f"{path}: no SYS_STATUS battery readings (not a MAVLink tlog?)")
    if len(anchors) < 2 or not pos:
        raise LogError(f"{path}: no GLOBAL_POSITION_INT (vehicle time and position)")
    an = np.array(anchors)
    an = an[np.argsort(an[:, 0], kind="stable")]
    s = np.array(sys_status)
    p = np.array(pos)
    p = p[np.argsort(p[:, 0], kind="stable")]
    t = np.interp(s[:, 0], an[:, 0], an[:, 1])
    c = np.array(consumed) if consumed else None
    cols = {
        "t": t,
        "v": s[:, 1],
        "i": s[:, 2],
        "c": np.interp(t, np.interp(c[:, 0], an[:, 0], an[:, 1]), c[:, 1])
        if c is not None
        else np.full(t.shape, np.nan),
        "vh": np.interp(t, p[:, 0], np.hypot(p[:, 2], p[:, 3])),
        "vz": -np.interp(t, p[:, 0], p[:, 4]),
        "alt": np.interp(t, p[:, 0], p[:, 1]),
    }
    fs = _finish(path, mass_kg, cols)
    return fs


def read_log(path: str | Path, mass_kg: float) -> Any:
    """Read one flight log by its suffix (``.bin``/``.BIN`` DataFlash, ``.tlog``).

    Raises
    ------
    LogError
        Missing file, unknown suffix, unreadable or corrupt log, or one without the battery,
        altitude or velocity messages calibration needs.
    """
    p = Path(path)
    if not p.is_file():
        raise LogError(f"{p}: no such log file")
    if p.stat().st_size == 0:
        raise LogError(f"{p}: empty file")
    suffix = p.suffix.lower()
    if suffix == ".bin":
        return read_dataflash(p, mass_kg)
    if suffix == ".tlog":
        return read_tlog(p, mass_kg)
    raise LogError(f"{p}: unknown log type {p.suffix!r} (expected .bin or .tlog)")
