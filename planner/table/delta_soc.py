"""The built ΔSOC table (:class:`DeltaSocTable`, also :data:`SocTable`) and its queries."""

from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planner.drone.power import _omega_h, _omega_v, max_horizontal_speed_mps
from planner.errors import ConfigMismatchError, InfeasibleError, OutOfTableError, ParameterError
from planner.table._common import ARRAYS, AXES, SCAN_POINTS, canonical_json
from planner.table.interp import SpeedChoice, bracket, hermite_slopes, hermite_value
from planner.table.model import DroneModel, TableAxes, table_config_hash
from planner.types import BoolArray, FloatArray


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
        for name in ARRAYS:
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
        grid = tuple(np.asarray(getattr(self.axes, n), dtype=np.float64) for n in AXES)
        object.__setattr__(self, "_grid", grid)
        speed = grid[2][np.newaxis, np.newaxis, :, np.newaxis]
        valid = ~self.hit_cutoff
        us: dict[bool, tuple[FloatArray, FloatArray]] = {}
        for classic, values in (
            (False, self.support_delta_soc),
            (True, self.support_classic_delta_soc),
        ):
            u = values * speed
            us[classic] = (u, hermite_slopes(grid[2], u, valid, axis=2))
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
        return {name: getattr(self, name) for name in ARRAYS}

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
        (iw, fw), (i_d, fd), (i_s, fs) = bracket(gw, w), bracket(gd, d), bracket(gs, s)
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

    def speed_columns(
        self, payload_kg: float, distance_m: float, soc: float, *, classic: bool = False
    ) -> tuple[FloatArray, FloatArray, BoolArray]:
        """The interpolant's column in speed at one task and start SOC: ``u = v·ΔSOC`` and
        ``du/dv`` at the speed nodes, blended over the payload, distance and SOC corners, and
        the cut-off flag of each speed node (any corner in use). Arguments inside the axes
        (not checked); for callers that evaluate the same interpolant (``planner.schedule``)."""
        return self._corner_columns(float(payload_kg), float(distance_m), float(soc), classic)

    def _eval_speed(
        self, col_u: FloatArray, col_m: FloatArray, v: FloatArray
    ) -> tuple[FloatArray, np.ndarray]:
        gv = self._grid[2]
        i = np.clip(np.searchsorted(gv, v, side="right") - 1, 0, gv.shape[0] - 2)
        h = gv[i + 1] - gv[i]
        t = (v - gv[i]) / h
        u = hermite_value(col_u[i], col_m[i], col_u[i + 1], col_m[i + 1], h, t)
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
        max_speed_mps: float | None = None,
    ) -> SpeedChoice:
        """ΔSOC of a task flown at a given speed, with its end SOC and cut-off flag.

        ``max_speed_mps``: the payload's :meth:`max_speed_mps` when the caller already has it
        (it solves the power model); computed when None.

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
        vmax = self.max_speed_mps(w) if max_speed_mps is None else float(max_speed_mps)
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
        self,
        payload_kg: float,
        distance_m: float,
        soc: float,
        *,
        classic: bool = False,
        max_speed_mps: float | None = None,
    ) -> SpeedChoice:
        """Speed minimising ΔSOC for a task, refined between the grid speeds.

        The interpolant's ΔSOC(v) is scanned densely over the feasible speeds
        ``[v_min, min(v_max_axis, v_max(payload))]`` and refined around its minimum (speed
        resolution ≈ 1e-5 of the range). Speeds whose interpolation cell hit cut-off are used
        only when every speed does (``hits_cutoff`` is then True). ``max_speed_mps``: the
        payload's :meth:`max_speed_mps` when the caller already has it (it solves the power
        model); computed when None.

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
        vmax = self.max_speed_mps(w) if max_speed_mps is None else float(max_speed_mps)
        vmin = self.axes.speed_mps[0]
        gv = self._grid[2]
        col_u, col_m, cut = self._corner_columns(w, d, s, classic)
        v = np.linspace(vmin, vmax, SCAN_POINTS)
        f, i = self._eval_speed(col_u, col_m, v)
        if not classic:
            t = (v - gv[i]) / (gv[i + 1] - gv[i])
            bad = (cut[i] & (t < 1)) | (cut[i + 1] & (t > 0))
            if not bad.all():
                f = np.where(bad, np.inf, f)
        k = int(np.argmin(f))
        step = (vmax - vmin) / (SCAN_POINTS - 1)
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
    h.update(canonical_json({"model": model.to_dict(), "axes": axes.to_dict()}).encode())
    for name in ARRAYS:
        arr = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{arr.dtype.str}:{arr.shape}".encode())
        h.update(arr.tobytes())
    return h.hexdigest()
