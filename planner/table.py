"""The ΔSOC table of the seed paper's Algorithm 1: build, save/load, interpolated queries.

``T[payload, distance, speed, start SOC] → ΔSOC`` for one drone model (airframe, pack, mission,
time step, loss terms). Every (payload, distance, speed) delivery profile (eq 11,
:func:`planner.drone.profile.delivery_profile`) is simulated on the battery engine from every
start SOC; the battery-aware ΔSOC and the classic (linear-energy) ΔSOC are stored side by side,
with masks of the cells that the rotors cannot fly (ω > ω_max) and of those that hit the
battery's cut-off.

**ΔSOC definition.** ``ΔSOC = SOC_eff(start) − SOC_eff(end of the task)``, where
``SOC_eff = SOC − C_unavail/Q − loss_f`` is the effective SOC of :mod:`planner.battery` (it
includes the rate-capacity loss, as the paper reports ΔSOC). Each task starts from a **rested**
battery (``C_unavail = 0``, RC voltages 0) with ``SOC = SOC_eff = soc``, as Algorithm 1 implies.
The end is read at the end of the task's own profile, before any rest. Chaining tasks with
``soc_next = soc − ΔSOC`` (the paper's scheduler) therefore treats the unavailable charge left
at the end of each task as lost and starts the next task rested: the rate-capacity loss is
counted once per task and never recovered, and the RC over-potentials are forgotten between
tasks. Both effects make a chain of tasks slightly pessimistic in SOC (the unavailable charge
recovers within minutes on the ground), while the cut-off timing of a task that starts right
after another under load can be slightly optimistic; see ``docs/drone.md``.

**Interpolation.** Queries inside the grid only (:class:`~planner.errors.OutOfTableError`
outside). The interpolated quantity is ``u = v·ΔSOC`` (v the cruise speed), which is linear in v
for the take-off and landing part of a task and smooth for the cruise part (ΔSOC itself varies
like 1/v). ``u`` is interpolated multilinearly in payload, distance and SOC, and with a local
cubic Hermite spline in speed (central-difference slopes). Cells beyond ω_max hold the analytic
continuation of eq 9 as interpolation support only; a query above the exact maximum speed of
its payload raises :class:`~planner.errors.InfeasibleError`, and the public ``delta_soc``
array holds NaN there.

References
----------
.. [1] Seed paper, IEEE Trans. Vehicular Technology 2019, section VI-C, Algorithm 1.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import tempfile
import zipfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from planner.battery import (
    PackParams,
    classic_delta_soc,
    get_pack,
    pack_from_dict,
    pack_to_dict,
    simulate_power,
)
from planner.drone.airframe import Airframe, airframe_from_dict, get_airframe
from planner.drone.power import _omega_h, _omega_v, max_horizontal_speed_mps
from planner.drone.profile import DeliveryMission, sample_segments, segment_table
from planner.errors import (
    ConfigMismatchError,
    InfeasibleError,
    OutOfTableError,
    ParameterError,
    PlannerError,
)
from planner.types import ArrayLike, BoolArray, FloatArray

__all__ = [
    "FILE_FORMAT",
    "FILE_VERSION",
    "DeltaSocTable",
    "DroneModel",
    "SocTable",
    "SpeedChoice",
    "TableAxes",
    "build_table",
    "default_table_path",
    "load_or_build",
    "load_table",
    "save_table",
    "simulate_tasks",
    "table_config_hash",
]

#: ``format`` key of a table file.
FILE_FORMAT = "socplan-delta-soc-table"
#: Version of the file layout (bump on any incompatible change).
FILE_VERSION = 1

#: A progress callback: ``progress(done_runs, total_runs)``.
Progress = Callable[[int, int], None]

_AXES = ("payload_kg", "distance_m", "speed_mps", "soc")
_ARRAYS = (
    "delta_soc",
    "classic_delta_soc",
    "feasible",
    "hit_cutoff",
    "support_delta_soc",
    "support_classic_delta_soc",
)

# Cost model of one batch-simulation step: ROW_OVERHEAD "row equivalents" of fixed Python/numpy
# overhead plus one unit per simulated row (measured on the battery engine: ≈ 50 µs per step and
# ≈ 0.16 µs per row-step, ratio ≈ 300). Only the build speed depends on it, never the results.
_ROW_OVERHEAD = 300.0
# Speed resolution of the best-speed search: a dense scan, then a finer one around its minimum.
_SCAN_POINTS = 801


def _canonical_json(data: Any) -> str:
    return json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)


def _sha256(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


# --------------------------------------------------------------------------------------------
# Model and axes
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class DroneModel:
    """Everything a ΔSOC table depends on.

    Parameters
    ----------
    airframe : Airframe
    pack : PackParams
    mission : DeliveryMission
        Height, vertical speed and dwell of every task in the table.
    dt_s : float
        Time step of the power waveforms and the battery simulation. [s]
    rate_capacity, frequency_loss : bool
        Loss terms of the battery engine (:func:`planner.battery.simulate_power`).
    """

    airframe: Airframe
    pack: PackParams
    mission: DeliveryMission = field(default_factory=DeliveryMission)
    dt_s: float = 1.0
    rate_capacity: bool = True
    frequency_loss: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.airframe, Airframe):
            raise ParameterError(
                f"airframe must be an Airframe, got {type(self.airframe).__name__}"
            )
        if not isinstance(self.pack, PackParams):
            raise ParameterError(f"pack must be a PackParams, got {type(self.pack).__name__}")
        if not isinstance(self.mission, DeliveryMission):
            raise ParameterError(
                f"mission must be a DeliveryMission, got {type(self.mission).__name__}"
            )
        if not (isinstance(self.dt_s, int | float) and math.isfinite(self.dt_s) and self.dt_s > 0):
            raise ParameterError(f"dt_s must be a finite number > 0, got {self.dt_s!r}")
        for name in ("rate_capacity", "frequency_loss"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(f"{name} must be a bool, got {getattr(self, name)!r}")

    @classmethod
    def default(cls) -> DroneModel:
        """AR.Drone 2.0 (``ardrone2``), the ``ecker3s1p`` pack, the seed's mission, dt 1 s.

        ``ecker3s1p`` is the fitted 3S 5 A·h pack (issue 9; docs/battery.md, "Which pack is the
        default"); ``lipo3s5000``, the scaled 850 mAh Chen cell, stays available by name.
        """
        return cls(airframe=get_airframe("ardrone2"), pack=get_pack("ecker3s1p"))

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dictionary (lossless; see :meth:`from_dict`)."""
        return {
            "airframe": self.airframe.to_dict(),
            "pack": pack_to_dict(self.pack),
            "mission": self.mission.to_dict(),
            "dt_s": float(self.dt_s),
            "rate_capacity": self.rate_capacity,
            "frequency_loss": self.frequency_loss,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> DroneModel:
        """Inverse of :meth:`to_dict`; ``airframe`` and ``pack`` may also be preset names.

        Raises
        ------
        ParameterError
            Not a mapping, unknown keys, missing ``airframe``/``pack`` or invalid values.
        """
        if not isinstance(data, Mapping):
            raise ParameterError(f"model must be a mapping, got {type(data).__name__}")
        known = {"airframe", "pack", "mission", "dt_s", "rate_capacity", "frequency_loss"}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ParameterError(f"model: unknown field(s) {', '.join(unknown)}")
        for key in ("airframe", "pack"):
            if key not in data:
                raise ParameterError(f"model: missing field {key!r}")
        af_spec = data["airframe"]
        airframe = (
            get_airframe(af_spec) if isinstance(af_spec, str) else airframe_from_dict(dict(af_spec))
        )
        pack_spec = data["pack"]
        pack = get_pack(pack_spec) if isinstance(pack_spec, str) else pack_from_dict(pack_spec)
        mission = DeliveryMission.from_dict(dict(data.get("mission", {})))
        return cls(
            airframe=airframe,
            pack=pack,
            mission=mission,
            dt_s=data.get("dt_s", 1.0),
            rate_capacity=data.get("rate_capacity", True),
            frequency_loss=data.get("frequency_loss", True),
        )

    def config_hash(self) -> str:
        """SHA-256 (hex) of the canonical JSON of :meth:`to_dict`."""
        return _sha256(_canonical_json(self.to_dict()))


def _axis(name: str, values: object) -> tuple[float, ...]:
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise ParameterError(f"axes.{name} must be a sequence of numbers, got {values!r}") from None
    if arr.ndim != 1 or arr.size < 2:
        raise ParameterError(f"axes.{name} must hold at least 2 values, got {values!r}")
    if not np.all(np.isfinite(arr)) or np.any(np.diff(arr) <= 0):
        raise ParameterError(f"axes.{name} must be finite and strictly increasing, got {values!r}")
    return tuple(float(x) for x in arr)


@dataclass(frozen=True, slots=True)
class TableAxes:
    """Grid of the table: payload [kg], one-way distance [m], cruise speed [m/s], start SOC [-].

    Each axis is a strictly increasing tuple of at least 2 values. Payload ≥ 0, distance ≥ 0,
    speed > 0, 0 < SOC ≤ 1.
    """

    payload_kg: tuple[float, ...]
    distance_m: tuple[float, ...]
    speed_mps: tuple[float, ...]
    soc: tuple[float, ...]

    def __post_init__(self) -> None:
        for name in _AXES:
            object.__setattr__(self, name, _axis(name, getattr(self, name)))
        if self.payload_kg[0] < 0:
            raise ParameterError(f"axes.payload_kg must be ≥ 0, got {self.payload_kg}")
        if self.distance_m[0] < 0:
            raise ParameterError(f"axes.distance_m must be ≥ 0, got {self.distance_m}")
        if self.speed_mps[0] <= 0:
            raise ParameterError(f"axes.speed_mps must be > 0, got {self.speed_mps}")
        if self.soc[0] <= 0 or self.soc[-1] > 1:
            raise ParameterError(f"axes.soc must be in (0, 1], got {self.soc}")

    @classmethod
    def paper(cls) -> TableAxes:
        """Algorithm 1's grid: 0.1–0.4 kg, 100–1000 m, 1–11 m/s, SOC 0.1–1.0 (4400 cells)."""
        return cls(
            payload_kg=tuple(round(0.1 * i, 10) for i in range(1, 5)),
            distance_m=tuple(100.0 * i for i in range(1, 11)),
            speed_mps=tuple(float(i) for i in range(1, 12)),
            soc=tuple(round(0.1 * i, 10) for i in range(1, 11)),
        )

    @property
    def shape(self) -> tuple[int, int, int, int]:
        """(n_payload, n_distance, n_speed, n_soc)."""
        return (len(self.payload_kg), len(self.distance_m), len(self.speed_mps), len(self.soc))

    @property
    def size(self) -> int:
        """Number of cells (battery runs)."""
        return int(np.prod(self.shape))

    def to_dict(self) -> dict[str, list[float]]:
        """JSON-safe dictionary of the four axes."""
        return {name: list(getattr(self, name)) for name in _AXES}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> TableAxes:
        """Axes from lists, or from ``{"start", "stop", "step"}`` ranges (stop included).

        Raises
        ------
        ParameterError
            Missing or unknown axis, or an invalid range.
        """
        if not isinstance(data, Mapping):
            raise ParameterError(f"axes must be a mapping, got {type(data).__name__}")
        unknown = sorted(set(data) - set(_AXES))
        if unknown:
            raise ParameterError(f"axes: unknown axis/axes {', '.join(unknown)}")
        default = cls.paper()
        values: dict[str, Any] = {}
        for name in _AXES:
            spec = data.get(name, getattr(default, name))
            if isinstance(spec, Mapping):
                try:
                    start, stop, step = (float(spec[k]) for k in ("start", "stop", "step"))
                except (KeyError, TypeError, ValueError):
                    raise ParameterError(
                        f"axes.{name} range needs numeric start, stop and step, got {spec!r}"
                    ) from None
                if not (step > 0 and stop >= start):
                    raise ParameterError(f"axes.{name} range needs step > 0, stop ≥ start")
                count = math.floor((stop - start) / step + 1e-9) + 1
                spec = [round(start + i * step, 12) for i in range(count)]
            values[name] = spec
        return cls(**values)


def table_config_hash(model: DroneModel, axes: TableAxes) -> str:
    """SHA-256 (hex) of the model and the axes: what names a cached table file."""
    return _sha256(_canonical_json({"model": model.to_dict(), "axes": axes.to_dict()}))


# --------------------------------------------------------------------------------------------
# Simulation of tasks (the table's cells and direct checks)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class _TaskRuns:
    delta_soc: FloatArray  # (N,), support values (also beyond ω_max)
    classic_delta_soc: FloatArray  # (N,)
    feasible: BoolArray  # (N,)
    hit_cutoff: BoolArray  # (N,)


def _plan_chunks(lengths: np.ndarray, rows_per_profile: int) -> list[np.ndarray]:
    """Group profiles (sorted by length) so that Σ T_chunk·(overhead + rows) is minimal."""
    order = np.argsort(lengths, kind="stable")
    sorted_len = lengths[order].astype(np.float64)
    m = sorted_len.shape[0]
    best = np.zeros(m + 1)
    prev = np.zeros(m + 1, dtype=np.int64)
    starts = np.arange(m)
    for j in range(1, m + 1):
        i = starts[:j]
        cost = best[i] + sorted_len[j - 1] * (_ROW_OVERHEAD + rows_per_profile * (j - i))
        k = int(np.argmin(cost))
        best[j] = cost[k]
        prev[j] = k
    chunks = []
    j = m
    while j > 0:
        chunks.append(order[prev[j] : j])
        j = int(prev[j])
    return chunks[::-1]


def _simulate_grid(
    model: DroneModel,
    payload_kg: FloatArray,
    distance_m: FloatArray,
    speed_mps: FloatArray,
    soc: FloatArray,
    progress: Progress | None = None,
) -> _TaskRuns:
    """Simulate M profiles × S start SOCs; returns arrays of shape (M·S,), SOC fastest."""
    durations, powers, _, feasible = segment_table(
        model.airframe, payload_kg, distance_m, speed_mps, model.mission, beyond_limit=True
    )
    power, lengths = sample_segments(durations, powers, model.dt_s)
    m, n_soc = power.shape[0], soc.shape[0]
    classic = classic_delta_soc(model.pack, power, model.dt_s)
    delta = np.empty((m, n_soc))
    hit = np.empty((m, n_soc), dtype=bool)
    total, done = m * n_soc, 0
    if progress is not None:
        progress(0, total)
    for chunk in _plan_chunks(lengths, n_soc):
        t_chunk = int(lengths[chunk].max())
        rows = np.repeat(power[chunk, :t_chunk], n_soc, axis=0)
        own = np.repeat(lengths[chunk], n_soc)
        res = simulate_power(
            model.pack,
            rows,
            model.dt_s,
            np.tile(soc, chunk.shape[0]),
            rate_capacity=model.rate_capacity,
            frequency_loss=model.frequency_loss,
            lengths=own,
            traces=False,
        )
        delta[chunk] = res.delta_soc.reshape(-1, n_soc)
        hit[chunk] = res.hit_cutoff.reshape(-1, n_soc)
        done += rows.shape[0]
        if progress is not None:
            progress(done, total)
    return _TaskRuns(
        delta_soc=delta.ravel(),
        classic_delta_soc=np.repeat(classic, n_soc),
        feasible=np.repeat(feasible, n_soc),
        hit_cutoff=hit.ravel(),
    )


def simulate_tasks(
    model: DroneModel,
    payload_kg: ArrayLike,
    distance_m: ArrayLike,
    speed_mps: ArrayLike,
    soc: ArrayLike,
) -> tuple[FloatArray, FloatArray, BoolArray, BoolArray]:
    """Direct simulation of tasks, without the table (the table's cells are built this way).

    Parameters
    ----------
    model : DroneModel
    payload_kg, distance_m, speed_mps, soc : float or array
        Broadcast together to N tasks. [kg], [m], [m/s], [-]

    Returns
    -------
    delta_soc : ndarray (N,)
        Battery-aware ΔSOC on SOC_eff from a rested start; NaN where infeasible. [-]
    classic_delta_soc : ndarray (N,)
        ∫P dt / (η·E_nominal); NaN where infeasible. [-]
    feasible : ndarray of bool (N,)
        Every leg has ω ≤ ω_max.
    hit_cutoff : ndarray of bool (N,)
        The battery reached cut-off (or could not deliver the power) before the task ended;
        ΔSOC is then the drop until that moment.

    Raises
    ------
    ParameterError
        Invalid input (SOC outside (0, 1], negative payload, ...).
    """
    arrays = np.broadcast_arrays(
        *(np.asarray(x, dtype=np.float64) for x in (payload_kg, distance_m, speed_mps, soc))
    )
    w, d, v, s = (a.ravel() for a in arrays)
    if np.any(~np.isfinite(s)) or np.any((s <= 0) | (s > 1)):
        raise ParameterError(f"soc must be in (0, 1], got {soc!r}")
    n = w.shape[0]
    durations, powers, _, feasible = segment_table(
        model.airframe, w, d, v, model.mission, beyond_limit=True
    )
    power, lengths = sample_segments(durations, powers, model.dt_s)
    classic = classic_delta_soc(model.pack, power, model.dt_s)
    res = simulate_power(
        model.pack,
        power,
        model.dt_s,
        s,
        rate_capacity=model.rate_capacity,
        frequency_loss=model.frequency_loss,
        lengths=lengths,
        traces=False,
    )
    nan = np.full(n, np.nan)
    return (
        np.where(feasible, res.delta_soc, nan),
        np.where(feasible, classic, nan),
        feasible,
        np.asarray(res.hit_cutoff, dtype=bool),
    )


# --------------------------------------------------------------------------------------------
# The table
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SpeedChoice:
    """A cruise speed for one task and what it costs.

    Attributes
    ----------
    speed_mps : float
        Cruise speed (both legs). [m/s]
    delta_soc : float
        ΔSOC of the task at that speed (on SOC_eff, rested start). [-]
    soc_end : float
        ``soc − delta_soc``. [-]
    hits_cutoff : bool
        The task reaches the battery's cut-off (battery-aware: a table cell of the
        interpolation stencil hit cut-off; classic: ``delta_soc ≥ soc``). The task cannot be
        completed from this SOC; ``delta_soc`` is then a lower bound.
    max_speed_mps : float
        Highest feasible speed for this payload within the table (ω ≤ ω_max). [m/s]
    """

    speed_mps: float
    delta_soc: float
    soc_end: float
    hits_cutoff: bool
    max_speed_mps: float = math.nan

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dictionary."""
        return {
            "speed_mps": self.speed_mps,
            "delta_soc": self.delta_soc,
            "soc_end": self.soc_end,
            "hits_cutoff": self.hits_cutoff,
            "max_speed_mps": self.max_speed_mps,
        }


def _hermite_slopes(x: FloatArray, u: FloatArray, valid: BoolArray, axis: int) -> FloatArray:
    """Finite-difference slopes du/dx along ``axis`` for a local cubic Hermite interpolant.

    Central differences where both neighbours are ``valid``; otherwise a 3-point (then 2-point)
    one-sided difference over valid nodes, so that a cell truncated by cut-off does not bend
    the interpolant of its valid neighbours. Nodes without a valid neighbour get slope 0.
    """
    u = np.moveaxis(u, axis, -1)
    ok = np.moveaxis(valid, axis, -1)
    n = x.shape[0]
    m = np.zeros_like(u)
    done = np.zeros(u.shape, dtype=bool)

    def take(mask: BoolArray, values: FloatArray, i: int) -> None:
        sel = mask & ~done[..., i]
        m[..., i] = np.where(sel, values, m[..., i])
        done[..., i] |= sel

    for i in range(n):
        if 0 < i < n - 1:
            take(
                ok[..., i - 1] & ok[..., i + 1],
                (u[..., i + 1] - u[..., i - 1]) / (x[i + 1] - x[i - 1]),
                i,
            )
        if i + 2 < n:
            h0, h1 = x[i + 1] - x[i], x[i + 2] - x[i + 1]
            fwd = (
                -(2 * h0 + h1) / (h0 * (h0 + h1)) * u[..., i]
                + (h0 + h1) / (h0 * h1) * u[..., i + 1]
                - h0 / (h1 * (h0 + h1)) * u[..., i + 2]
            )
            take(ok[..., i + 1] & ok[..., i + 2], fwd, i)
        if i - 2 >= 0:
            h0, h1 = x[i - 1] - x[i - 2], x[i] - x[i - 1]
            bwd = (
                h1 / (h0 * (h0 + h1)) * u[..., i - 2]
                - (h0 + h1) / (h0 * h1) * u[..., i - 1]
                + (2 * h1 + h0) / (h1 * (h0 + h1)) * u[..., i]
            )
            take(ok[..., i - 1] & ok[..., i - 2], bwd, i)
        if i + 1 < n:
            take(ok[..., i + 1], (u[..., i + 1] - u[..., i]) / (x[i + 1] - x[i]), i)
        if i - 1 >= 0:
            take(ok[..., i - 1], (u[..., i] - u[..., i - 1]) / (x[i] - x[i - 1]), i)
    return np.moveaxis(m, -1, axis)


def _bracket(axis: FloatArray, x: float) -> tuple[int, float]:
    """Interval index i (axis[i] ≤ x ≤ axis[i+1]) and the fraction within it."""
    i = int(np.searchsorted(axis, x, side="right")) - 1
    i = min(max(i, 0), axis.shape[0] - 2)
    return i, (x - axis[i]) / (axis[i + 1] - axis[i])


@dataclass(frozen=True, eq=False)
class DeltaSocTable:
    """A built ΔSOC table (Algorithm 1). Also exported as :data:`SocTable`.

    Attributes
    ----------
    model : DroneModel
    axes : TableAxes
    delta_soc : ndarray (n_payload, n_distance, n_speed, n_soc)
        Battery-aware ΔSOC; NaN where infeasible. [-]
    classic_delta_soc : ndarray, same shape
        Classic ΔSOC ∫P dt/(η·E_nominal); NaN where infeasible. [-]
    feasible : ndarray of bool, same shape
        ω ≤ ω_max on every leg.
    hit_cutoff : ndarray of bool, same shape
        The battery reached cut-off before the end of the task.
    support_delta_soc, support_classic_delta_soc : ndarray, same shape
        The same quantities continued beyond ω_max (eq 9 past its limit): interpolation
        support only, never reported.
    content_hash : str
        SHA-256 of the configuration and every array (see ``docs/drone.md``).
    """

    model: DroneModel
    axes: TableAxes
    delta_soc: FloatArray
    classic_delta_soc: FloatArray
    feasible: BoolArray
    hit_cutoff: BoolArray
    support_delta_soc: FloatArray
    support_classic_delta_soc: FloatArray
    content_hash: str = ""
    _grid: tuple[FloatArray, ...] = field(init=False, repr=False)
    _u: dict[bool, tuple[FloatArray, FloatArray]] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        shape = self.axes.shape
        for name in _ARRAYS:
            arr = getattr(self, name)
            dtype = np.bool_ if name in ("feasible", "hit_cutoff") else np.float64
            arr = np.array(arr, dtype=dtype)
            if arr.shape != shape:
                raise ParameterError(f"table.{name} must have shape {shape}, got {arr.shape}")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        for name in ("support_delta_soc", "support_classic_delta_soc"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ParameterError(f"table.{name} must be finite")
        expected = _content_hash(self.model, self.axes, self._arrays())
        if self.content_hash and self.content_hash != expected:
            raise ConfigMismatchError(
                f"content hash mismatch: stored {self.content_hash[:16]}…, arrays give "
                f"{expected[:16]}… (file modified or corrupt)"
            )
        object.__setattr__(self, "content_hash", expected)
        grid = tuple(np.asarray(getattr(self.axes, n), dtype=np.float64) for n in _AXES)
        object.__setattr__(self, "_grid", grid)
        speed = grid[2][np.newaxis, np.newaxis, :, np.newaxis]
        valid = ~self.hit_cutoff
        us: dict[bool, tuple[FloatArray, FloatArray]] = {}
        for classic, values in (
            (False, self.support_delta_soc),
            (True, self.support_classic_delta_soc),
        ):
            u = values * speed
            us[classic] = (u, _hermite_slopes(grid[2], u, valid, axis=2))
        object.__setattr__(self, "_u", us)

    def interpolant_nodes(self, *, classic: bool = False) -> tuple[FloatArray, FloatArray]:
        """The interpolant's node values ``u = v·ΔSOC`` and speed slopes ``du/dv``.

        Both of shape (n_payload, n_distance, n_speed, n_soc), read-only; for callers that
        evaluate the same interpolant vectorised (``planner.schedule``).
        """
        u, m = self._u[classic]
        u.setflags(write=False)
        m.setflags(write=False)
        return u, m

    def _arrays(self) -> dict[str, np.ndarray]:
        return {name: getattr(self, name) for name in _ARRAYS}

    # ---- queries ------------------------------------------------------------------------

    def _check_inside(self, name: str, value: float) -> float:
        try:
            x = float(value)
        except (TypeError, ValueError):
            raise ParameterError(f"{name} must be a number, got {value!r}") from None
        if not math.isfinite(x):
            raise ParameterError(f"{name} must be finite, got {value!r}")
        axis = getattr(self.axes, name)
        if not axis[0] <= x <= axis[-1]:
            raise OutOfTableError(
                f"{name} = {x:g} is outside the table's {name} axis [{axis[0]:g}, {axis[-1]:g}]"
            )
        return x

    def max_speed_mps(self, payload_kg: float) -> float:
        """Highest feasible cruise speed for ``payload_kg`` within the speed axis. [m/s]

        Raises
        ------
        OutOfTableError
            Payload outside the payload axis.
        InfeasibleError
            No speed of the axis is feasible (or the loaded take-off exceeds ω_max).
        """
        w = self._check_inside("payload_kg", payload_kg)
        af = self.model.airframe
        mission = self.model.mission
        climb = float(_omega_v(af, np.asarray(w), np.asarray(mission.vertical_speed_mps)))
        if climb > af.omega_max_rad_s:
            raise InfeasibleError(
                f"payload_kg = {w:g}: take-off at {mission.vertical_speed_mps:g} m/s needs "
                f"ω = {climb:.1f} rad/s > ω_max = {af.omega_max_rad_s:g} rad/s"
            )
        if mission.dwell_hover and mission.dwell_s > 0:
            hover = float(_omega_h(af, np.asarray(w), np.asarray(0.0)))
            if hover > af.omega_max_rad_s:
                raise InfeasibleError(f"payload_kg = {w:g}: cannot hover during the dwell")
        vmax = float(max_horizontal_speed_mps(af, w))
        speeds = self.axes.speed_mps
        if not vmax >= speeds[0]:
            raise InfeasibleError(
                f"payload_kg = {w:g}: maximum speed {vmax:.2f} m/s is below the table's "
                f"slowest speed {speeds[0]:g} m/s"
            )
        return min(vmax, speeds[-1])

    def _corner_columns(
        self, w: float, d: float, s: float, classic: bool
    ) -> tuple[FloatArray, FloatArray, BoolArray]:
        """u(v) and du/dv at the speed nodes blended over payload, distance, SOC corners."""
        gw, gd, _, gs = self._grid
        (iw, fw), (i_d, fd), (i_s, fs) = _bracket(gw, w), _bracket(gd, d), _bracket(gs, s)
        u, mu = self._u[classic]
        ww = np.array([1 - fw, fw])
        wd = np.array([1 - fd, fd])
        ws = np.array([1 - fs, fs])
        weights = ww[:, None, None] * wd[None, :, None] * ws[None, None, :]
        sl = (slice(iw, iw + 2), slice(i_d, i_d + 2), slice(None), slice(i_s, i_s + 2))
        col_u = np.einsum("abvc,abc->v", u[sl], weights)
        col_m = np.einsum("abvc,abc->v", mu[sl], weights)
        used = weights > 0
        cut = np.any(self.hit_cutoff[sl] & used[:, :, None, :], axis=(0, 1, 3))
        return col_u, col_m, cut

    def _eval_speed(
        self, col_u: FloatArray, col_m: FloatArray, v: FloatArray
    ) -> tuple[FloatArray, np.ndarray]:
        gv = self._grid[2]
        i = np.clip(np.searchsorted(gv, v, side="right") - 1, 0, gv.shape[0] - 2)
        h = gv[i + 1] - gv[i]
        t = (v - gv[i]) / h
        t2, t3 = t * t, t * t * t
        u = (
            (2 * t3 - 3 * t2 + 1) * col_u[i]
            + (t3 - 2 * t2 + t) * h * col_m[i]
            + (-2 * t3 + 3 * t2) * col_u[i + 1]
            + (t3 - t2) * h * col_m[i + 1]
        )
        return u / v, i

    def _choice(
        self, w: float, d: float, v: float, s: float, classic: bool, vmax: float
    ) -> SpeedChoice:
        col_u, col_m, cut = self._corner_columns(w, d, s, classic)
        value, i = self._eval_speed(col_u, col_m, np.array([v]))
        dsoc = float(value[0])
        k = int(i[0])
        if classic:
            hits = dsoc >= s
        else:
            t = (v - self._grid[2][k]) / (self._grid[2][k + 1] - self._grid[2][k])
            hits = bool((cut[k] and t < 1) or (cut[k + 1] and t > 0))
        return SpeedChoice(float(v), dsoc, s - dsoc, bool(hits), vmax)

    def at_speed(
        self,
        payload_kg: float,
        distance_m: float,
        speed_mps: float,
        soc: float,
        *,
        classic: bool = False,
    ) -> SpeedChoice:
        """ΔSOC of a task flown at a given speed, with its end SOC and cut-off flag.

        Raises
        ------
        OutOfTableError
            A value outside its axis (the message names the axis and its bounds).
        InfeasibleError
            ``speed_mps`` above the payload's maximum feasible speed (ω > ω_max).
        """
        w = self._check_inside("payload_kg", payload_kg)
        d = self._check_inside("distance_m", distance_m)
        v = self._check_inside("speed_mps", speed_mps)
        s = self._check_inside("soc", soc)
        vmax = self.max_speed_mps(w)
        if v > vmax:
            raise InfeasibleError(
                f"speed_mps = {v:g} exceeds the maximum feasible speed {vmax:.3f} m/s for "
                f"payload_kg = {w:g} (ω > ω_max = {self.model.airframe.omega_max_rad_s:g} rad/s)"
            )
        return self._choice(w, d, v, s, classic, vmax)

    def delta_soc_at(
        self,
        payload_kg: float,
        distance_m: float,
        speed_mps: float,
        soc: float,
        *,
        classic: bool = False,
    ) -> float:
        """Interpolated ΔSOC of a task (battery-aware, or ``classic=True``). [-]

        Parameters
        ----------
        payload_kg : float
            [kg]
        distance_m : float
            One-way distance. [m]
        speed_mps : float
            Cruise speed. [m/s]
        soc : float
            Start SOC (rested battery). [-]

        Raises
        ------
        OutOfTableError
            A value outside its axis; the table never extrapolates.
        InfeasibleError
            The speed is above the payload's maximum feasible speed.
        """
        return self.at_speed(payload_kg, distance_m, speed_mps, soc, classic=classic).delta_soc

    def best_speed(
        self, payload_kg: float, distance_m: float, soc: float, *, classic: bool = False
    ) -> SpeedChoice:
        """Speed minimising ΔSOC for a task, refined between the grid speeds.

        The interpolant's ΔSOC(v) is scanned densely over the feasible speeds
        ``[v_min, min(v_max_axis, v_max(payload))]`` and refined around its minimum (speed
        resolution ≈ 1e-5 of the range). Speeds whose interpolation cell hit cut-off are used
        only when every speed does (``hits_cutoff`` is then True).

        Raises
        ------
        OutOfTableError
            A value outside its axis.
        InfeasibleError
            No feasible speed for this payload.
        """
        w = self._check_inside("payload_kg", payload_kg)
        d = self._check_inside("distance_m", distance_m)
        s = self._check_inside("soc", soc)
        vmax = self.max_speed_mps(w)
        vmin = self.axes.speed_mps[0]
        gv = self._grid[2]
        col_u, col_m, cut = self._corner_columns(w, d, s, classic)
        v = np.linspace(vmin, vmax, _SCAN_POINTS)
        f, i = self._eval_speed(col_u, col_m, v)
        if not classic:
            t = (v - gv[i]) / (gv[i + 1] - gv[i])
            bad = (cut[i] & (t < 1)) | (cut[i + 1] & (t > 0))
            if not bad.all():
                f = np.where(bad, np.inf, f)
        k = int(np.argmin(f))
        step = (vmax - vmin) / (_SCAN_POINTS - 1)
        lo, hi = max(vmin, v[k] - step), min(vmax, v[k] + step)
        if hi > lo:
            v2 = np.linspace(lo, hi, 201)
            f2, i2 = self._eval_speed(col_u, col_m, v2)
            if not classic:
                t2 = (v2 - gv[i2]) / (gv[i2 + 1] - gv[i2])
                bad2 = (cut[i2] & (t2 < 1)) | (cut[i2 + 1] & (t2 > 0))
                if not bad2.all():
                    f2 = np.where(bad2, np.inf, f2)
            k2 = int(np.argmin(f2))
            if f2[k2] <= f[k]:
                return self._choice(w, d, float(v2[k2]), s, classic, vmax)
        return self._choice(w, d, float(v[k]), s, classic, vmax)

    def summary(self) -> dict[str, Any]:
        """Counts and ranges for display (``socplan table info``)."""
        feasible = self.feasible
        ok = feasible & ~self.hit_cutoff
        return {
            "cells": int(self.axes.size),
            "shape": list(self.axes.shape),
            "feasible_cells": int(feasible.sum()),
            "infeasible_cells": int((~feasible).sum()),
            "hit_cutoff_cells": int((self.hit_cutoff & feasible).sum()),
            "delta_soc_min": float(np.min(self.delta_soc[ok])) if ok.any() else math.nan,
            "delta_soc_max": float(np.max(self.delta_soc[ok])) if ok.any() else math.nan,
            "content_hash": self.content_hash,
            "config_hash": table_config_hash(self.model, self.axes),
        }


#: The contract name of :class:`DeltaSocTable` (docs/architecture.md).
SocTable = DeltaSocTable


def _content_hash(model: DroneModel, axes: TableAxes, arrays: Mapping[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    h.update(_canonical_json({"model": model.to_dict(), "axes": axes.to_dict()}).encode())
    for name in _ARRAYS:
        arr = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{arr.dtype.str}:{arr.shape}".encode())
        h.update(arr.tobytes())
    return h.hexdigest()


def build_table(
    model: DroneModel, axes: TableAxes | None = None, progress: Progress | None = None
) -> DeltaSocTable:
    """Build the ΔSOC table (Algorithm 1): every profile × every start SOC.

    All (payload, distance, speed) profiles and start SOCs run through
    :func:`planner.battery.simulate_power` in a few batches grouped by profile length (each
    row is frozen after its own end, so padding costs no ΔSOC).

    Parameters
    ----------
    model : DroneModel
    axes : TableAxes, optional
        Default :meth:`TableAxes.paper` (4400 cells).
    progress : callable, optional
        Called as ``progress(done_runs, total_runs)`` after each batch.

    Returns
    -------
    DeltaSocTable
    """
    axes = TableAxes.paper() if axes is None else axes
    if not isinstance(model, DroneModel):
        raise ParameterError(f"model must be a DroneModel, got {type(model).__name__}")
    if not isinstance(axes, TableAxes):
        raise ParameterError(f"axes must be a TableAxes, got {type(axes).__name__}")
    nw, nd, nv, ns = axes.shape
    w, d, v = np.meshgrid(axes.payload_kg, axes.distance_m, axes.speed_mps, indexing="ij")
    runs = _simulate_grid(
        model, w.ravel(), d.ravel(), v.ravel(), np.asarray(axes.soc), progress=progress
    )
    shape = (nw, nd, nv, ns)
    support = runs.delta_soc.reshape(shape)
    support_classic = runs.classic_delta_soc.reshape(shape)
    feasible = runs.feasible.reshape(shape)
    return DeltaSocTable(
        model=model,
        axes=axes,
        delta_soc=np.where(feasible, support, np.nan),
        classic_delta_soc=np.where(feasible, support_classic, np.nan),
        feasible=feasible,
        hit_cutoff=runs.hit_cutoff.reshape(shape),
        support_delta_soc=support,
        support_classic_delta_soc=support_classic,
    )


# --------------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------------


def save_table(table: DeltaSocTable, path: str | Path) -> None:
    """Write a table to one ``.npz`` file (atomically: a temporary file, then a rename).

    The file holds ``meta.json`` (format, version, the full model configuration, the axes,
    the content hash, units, the ΔSOC definition) and one array per field; see
    ``docs/drone.md``.
    """
    if not isinstance(table, DeltaSocTable):
        raise ParameterError(f"table must be a DeltaSocTable, got {type(table).__name__}")
    path = Path(path)
    meta = {
        "format": FILE_FORMAT,
        "version": FILE_VERSION,
        "model": table.model.to_dict(),
        "axes": table.axes.to_dict(),
        "config_hash": table_config_hash(table.model, table.axes),
        "content_hash": table.content_hash,
        "units": {
            "payload_kg": "kg",
            "distance_m": "m",
            "speed_mps": "m/s",
            "soc": "1",
            "delta_soc": "1",
        },
        "dimensions": list(_AXES),
        "delta_soc_definition": (
            "SOC_eff(start) - SOC_eff(end of task), SOC_eff = SOC - C_unavail/Q - loss_f; "
            "rested start (C_unavail = 0, RC voltages 0, SOC = SOC_eff = soc)"
        ),
    }
    buf = io.BytesIO()
    arrays: dict[str, Any] = {
        "meta_json": np.frombuffer(_canonical_json(meta).encode("utf-8"), dtype=np.uint8),
        **{name: np.ascontiguousarray(getattr(table, name)) for name in _ARRAYS},
        **{f"axis_{name}": np.asarray(getattr(table.axes, name)) for name in _AXES},
    }
    np.savez(buf, **arrays)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(buf.getvalue())
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _differences(expected: Any, stored: Any, prefix: str) -> list[str]:
    if isinstance(expected, dict) and isinstance(stored, dict):
        out: list[str] = []
        for key in sorted(set(expected) | set(stored)):
            sub = f"{prefix}.{key}" if prefix else str(key)
            if key not in stored:
                out.append(f"{sub}: missing in the table, expected {expected[key]!r}")
            elif key not in expected:
                out.append(f"{sub}: table has {stored[key]!r}, not in the expected model")
            else:
                out.extend(_differences(expected[key], stored[key], sub))
        return out
    if expected != stored:
        return [f"{prefix}: table has {_short(stored)}, expected {_short(expected)}"]
    return []


def _short(value: Any) -> str:
    text = json.dumps(value, ensure_ascii=False)
    return text if len(text) <= 60 else text[:57] + "..."


def load_table(
    path: str | Path, expect: DroneModel | None = None, *, expect_axes: TableAxes | None = None
) -> DeltaSocTable:
    """Read a table written by :func:`save_table`; check it against the expected model.

    Parameters
    ----------
    path : str or Path
    expect : DroneModel, optional
        The model the caller will plan with; any difference is an error.
    expect_axes : TableAxes, optional
        Also require these axes.

    Raises
    ------
    ConfigMismatchError
        The table was built for another model (the message names the first differing field,
        e.g. ``model.airframe.cd_af_m2``, and counts the others), or its content hash does
        not match its arrays.
    ParameterError
        Not a socplan table file (wrong format or version, missing arrays).
    FileNotFoundError
        No such file.
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            if "meta_json" not in data.files:
                raise ParameterError(f"{path}: not a socplan ΔSOC table (no meta_json)")
            meta = json.loads(bytes(data["meta_json"]).decode("utf-8"))
            missing = [n for n in _ARRAYS if n not in data.files]
            if missing:
                raise ParameterError(f"{path}: missing array(s) {', '.join(missing)}")
            arrays = {name: data[name] for name in _ARRAYS}
    except (zipfile.BadZipFile, EOFError, OSError, ValueError) as exc:
        # ValueError covers numpy's "pickled data" refusal and bad JSON or UTF-8.
        passthrough = FileNotFoundError | IsADirectoryError | PermissionError | PlannerError
        if isinstance(exc, passthrough):
            raise
        raise ParameterError(f"{path}: not a readable socplan ΔSOC table ({exc})") from None
    if not isinstance(meta, dict) or meta.get("format") != FILE_FORMAT:
        raise ParameterError(f"{path}: not a socplan ΔSOC table (format {meta.get('format')!r})")
    if meta.get("version") != FILE_VERSION:
        raise ParameterError(
            f"{path}: table file version {meta.get('version')!r}, this socplan reads "
            f"{FILE_VERSION}; rebuild it with `socplan table build`"
        )
    if expect is not None:
        # Compare in JSON form, as stored (tuples become lists, floats round-trip exactly).
        expected = json.loads(_canonical_json(expect.to_dict()))
        diffs = _differences(expected, meta["model"], "model")
        if diffs:
            more = f" (and {len(diffs) - 1} more)" if len(diffs) > 1 else ""
            raise ConfigMismatchError(f"{path}: table built for another model: {diffs[0]}{more}")
    if expect_axes is not None:
        expected_axes = json.loads(_canonical_json(expect_axes.to_dict()))
        diffs = _differences(expected_axes, meta["axes"], "axes")
        if diffs:
            raise ConfigMismatchError(f"{path}: table has other axes: {diffs[0]}")
    model = DroneModel.from_dict(meta["model"])
    axes = TableAxes.from_dict(meta["axes"])
    return DeltaSocTable(
        model=model, axes=axes, content_hash=str(meta.get("content_hash", "")), **arrays
    )


def default_table_path(
    data_dir: str | Path, model: DroneModel | None = None, axes: TableAxes | None = None
) -> Path:
    """Cache path of a table: ``data_dir / "dsoc-table-<config hash[:16]>.npz"``.

    The name depends on the model and axes (default: :meth:`DroneModel.default`,
    :meth:`TableAxes.paper`), so another configuration never picks up a stale file.
    """
    model = DroneModel.default() if model is None else model
    axes = TableAxes.paper() if axes is None else axes
    return Path(data_dir) / f"dsoc-table-{table_config_hash(model, axes)[:16]}.npz"


def load_or_build(
    model: DroneModel,
    axes: TableAxes | None,
    path: str | Path,
    progress: Progress | None = None,
) -> DeltaSocTable:
    """Load the table at ``path`` if it matches ``model`` and ``axes``, else build and save it.

    A file that is missing, unreadable, of another version or built for another
    configuration is rebuilt and replaced atomically.
    """
    axes = TableAxes.paper() if axes is None else axes
    path = Path(path)
    if path.is_file():
        try:
            return load_table(path, expect=model, expect_axes=axes)
        except (ConfigMismatchError, ParameterError):
            pass
    table = build_table(model, axes, progress=progress)
    save_table(table, path)
    return table
