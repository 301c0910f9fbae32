"""The delivery profile of the seed paper (eq 11, Fig 8) as a power waveform.

One delivery is a piecewise-constant power sequence::

    take-off loaded   (h / v_v at P_v(w_p, +v_v))
    cruise out        (d / v_h at P_h(w_p, v_h))
    land loaded       (h / v_v at P_v(w_p, −v_v))
    dwell             (optional, dwell_s at the dwell power)
    take-off empty    (h / v_v at P_v(0, +v_v))
    cruise back       (d / v_h at P_h(0, v_h))
    land empty        (h / v_v at P_v(0, −v_v))

Its energy is exactly eq (11) (plus the dwell). The waveform the battery engine takes is the
**cell average** of that step function on a grid of ``dt_s``: step k holds
``(E(t_{k+1}) − E(t_k)) / dt_s`` with E the cumulative energy, so a step that straddles two
segments carries their time-weighted mean, and the last step, which reaches past the end of the
flight, carries the remaining energy spread over a full ``dt_s``. The sampled energy therefore
equals eq (11) to rounding, and the waveform lasts ``ceil(duration / dt_s)`` steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.drone.airframe import Airframe
from planner.drone.delivery import DeliveryMission
from planner.drone.segments import segment_rows
from planner.errors import InfeasibleError, ParameterError
from planner.types import ArrayLike, BoolArray, FloatArray, IntArray

__all__ = [
    "SEGMENT_NAMES",
    "DeliveryMission",
    "PowerProfile",
    "Segment",
    "delivery_profile",
    "sample_segments",
    "segment_table",
    "step_counts",
]

#: Segment names, in flight order (``dwell`` is present with zero duration when dwell_s = 0).
SEGMENT_NAMES: tuple[str, ...] = (
    "takeoff_loaded",
    "cruise_out",
    "land_loaded",
    "dwell",
    "takeoff_empty",
    "cruise_back",
    "land_empty",
)
_LOADED = (True, True, True, True, False, False, False)

#: Relative slack when counting steps, so that an exact multiple of dt_s is not rounded up.
_STEP_SLACK = 1e-9


@dataclass(frozen=True, slots=True)
class Segment:
    """One constant-power part of a delivery.

    Attributes
    ----------
    name : str
        One of :data:`SEGMENT_NAMES`.
    duration_s : float
        [s]
    power_w : float
        Motor-side electrical power. [W]
    payload_kg : float
        Payload on board. [kg]
    speed_mps : float
        Horizontal speed for cruise, vertical speed (negative descending) for take-off and
        landing, 0 for the dwell. [m/s]
    omega_rad_s : float
        Rotor speed (0 when landed). [rad/s]
    """

    name: str
    duration_s: float
    power_w: float
    payload_kg: float
    speed_mps: float
    omega_rad_s: float

    @property
    def energy_j(self) -> float:
        """[J]"""
        return self.power_w * self.duration_s


@dataclass(frozen=True, slots=True)
class PowerProfile:
    """A delivery as a power waveform for :func:`planner.battery.simulate_power`.

    Attributes
    ----------
    dt_s : float
        Time step of ``power_w``. [s]
    power_w : ndarray, shape (T,)
        Cell-averaged motor-side power of each step, T = ceil(duration_s / dt_s). [W]
    segments : tuple of Segment
        The exact piecewise-constant profile (eq 11).
    energy_j : float
        Exact energy of the segments, Σ P·t (eq 11 plus dwell). [J]
    duration_s : float
        Exact flight time including the dwell. [s]
    """

    dt_s: float
    power_w: FloatArray
    segments: tuple[Segment, ...]
    energy_j: float
    duration_s: float

    @property
    def n_steps(self) -> int:
        """Number of samples in :attr:`power_w`."""
        return int(self.power_w.shape[0])


def segment_table(
    af: Airframe,
    payload_kg: ArrayLike,
    distance_m: ArrayLike,
    speed_mps: ArrayLike,
    mission: DeliveryMission,
    *,
    beyond_limit: bool = False,
) -> tuple[FloatArray, FloatArray, FloatArray, BoolArray]:
    """Durations, powers and rotor speeds of the seven segments for many tasks at once.

    Parameters
    ----------
    af : Airframe
    payload_kg, distance_m, speed_mps : float or array
        Broadcast together to N tasks (flattened). Payload ≥ 0 [kg], distance ≥ 0 [m],
        cruise speed > 0 [m/s].
    mission : DeliveryMission
    beyond_limit : bool
        If False (default) the power of a segment with ω > ω_max is NaN. If True it is the
        eq (9) polynomial evaluated beyond its limit — an analytic continuation used only as
        interpolation support by :mod:`planner.table`; the ``feasible`` output still says which
        tasks are infeasible.

    Returns
    -------
    durations_s : ndarray (N, 7)
        [s]
    powers_w : ndarray (N, 7)
        [W]
    omegas_rad_s : ndarray (N, 7)
        [rad/s]
    feasible : ndarray of bool (N,)
        True where every segment has ω ≤ ω_max.

    Raises
    ------
    ParameterError
        Negative payload or distance, non-positive speed, non-finite input.
    """
    rows = _checked_rows(payload_kg, distance_m, speed_mps)
    if rows is not None:  # a plan's few rows, valid: no array checks to make
        return segment_rows(af, *rows, mission, beyond_limit)
    arrays = []
    for name, value in (
        ("payload_kg", payload_kg),
        ("distance_m", distance_m),
        ("speed_mps", speed_mps),
    ):
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise ParameterError(f"{name} must be a number or array, got {value!r}") from None
        if not np.all(np.isfinite(arr)):
            raise ParameterError(f"{name} must be finite, got {value!r}")
        arrays.append(arr)
    payload, distance, speed = (a.ravel() for a in np.broadcast_arrays(*arrays))
    if np.any(payload < 0):
        raise ParameterError(f"payload_kg must be ≥ 0, got {payload_kg!r}")
    if np.any(distance < 0):
        raise ParameterError(f"distance_m must be ≥ 0, got {distance_m!r}")
    if np.any(speed <= 0):
        raise ParameterError(f"speed_mps must be > 0, got {speed_mps!r}")
    return segment_rows(af, payload, distance, speed, mission, beyond_limit)


def step_counts(durations_s: FloatArray, dt_s: float) -> IntArray:
    """Steps of ``dt_s`` per profile row, as :func:`sample_segments` counts them. [-]

    ``durations_s`` : ndarray (N, S) of segment durations [s]; ceil(total / dt_s), at least 1
    (an exact multiple of ``dt_s`` is not rounded up).
    """
    total = np.asarray(durations_s, dtype=np.float64).sum(axis=1)
    n_steps: IntArray = np.maximum(np.ceil(total / dt_s * (1.0 - _STEP_SLACK)).astype(np.int64), 1)
    return n_steps


def _checked_rows(
    payload: ArrayLike, distance: ArrayLike, speed: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray] | None:
    """The three inputs as they are when they are C-ordered 1-D float arrays of one length up
    to 64, finite, payload and distance ≥ 0 and speed > 0 (checked on Python floats: the
    array checks cost more than a few rows' arithmetic); None otherwise (the caller checks
    and raises as before)."""
    arrays = (payload, distance, speed)
    n = -1
    for a in arrays:
        if not (
            isinstance(a, np.ndarray)
            and a.dtype == np.float64
            and a.ndim == 1
            and a.flags.c_contiguous
            and a.shape[0] <= 64
            and (n < 0 or a.shape[0] == n)
        ):
            return None
        n = a.shape[0]
    w, d, v = (a.tolist() for a in arrays)  # type: ignore[union-attr]
    if not all(0.0 <= x < math.inf for x in w) or not all(0.0 <= x < math.inf for x in d):
        return None
    if not all(0.0 < x < math.inf for x in v):
        return None
    return payload, distance, speed  # type: ignore[return-value]


def sample_segments(
    durations_s: FloatArray, powers_w: FloatArray, dt_s: float
) -> tuple[FloatArray, IntArray]:
    """Cell-average piecewise-constant profiles on a ``dt_s`` grid (energy-preserving).

    Parameters
    ----------
    durations_s, powers_w : ndarray (N, S)
        Segment durations [s] and powers [W], in flight order.
    dt_s : float
        Time step. [s]

    Returns
    -------
    power_w : ndarray (N, T_max)
        Row i holds ``n_steps[i]`` cell averages, then zeros (padding). [W]
    n_steps : ndarray of int (N,)
        ceil(duration / dt_s) per row.
    """
    if not (math.isfinite(dt_s) and dt_s > 0):
        raise ParameterError(f"dt_s must be a finite number > 0, got {dt_s!r}")
    durations = np.asarray(durations_s, dtype=np.float64)
    powers = np.asarray(powers_w, dtype=np.float64)
    n_steps = step_counts(durations, dt_s)
    t_max = int(n_steps.max()) if n_steps.size else 0
    out = np.zeros((durations.shape[0], t_max))
    edges = np.arange(t_max + 1, dtype=np.float64) * dt_s
    bounds = np.concatenate([np.zeros((durations.shape[0], 1)), np.cumsum(durations, axis=1)], 1)
    cum_e = np.concatenate(
        [np.zeros((durations.shape[0], 1)), np.cumsum(durations * powers, axis=1)], 1
    )
    for i in range(durations.shape[0]):
        k = int(n_steps[i])
        # E(t) is piecewise linear and flat after the end; np.interp holds the last value there.
        e_at = np.interp(edges[: k + 1], bounds[i], cum_e[i])
        out[i, :k] = np.diff(e_at) / dt_s
    return out, n_steps


def delivery_profile(
    af: Airframe,
    payload_kg: float,
    distance_m: float,
    speed_mps: float,
    mission: DeliveryMission | None = None,
    dt_s: float = 1.0,
) -> PowerProfile:
    """Power waveform of one delivery (seed eq 11, Fig 8).

    Parameters
    ----------
    af : Airframe
    payload_kg : float
        Payload carried out (≥ 0); the way back is empty. [kg]
    distance_m : float
        One-way distance d (≥ 0). [m]
    speed_mps : float
        Cruise speed v_h (> 0), both legs. [m/s]
    mission : DeliveryMission, optional
        Height, vertical speed and dwell; the seed's values by default.
    dt_s : float
        Time step of the waveform. [s]

    Returns
    -------
    PowerProfile

    Raises
    ------
    InfeasibleError
        A leg needs ω > ω_max; the message names the leg, its rotor speed and the limit.
    ParameterError
        Invalid input.

    Examples
    --------
    >>> from planner.drone.airframe import ARDRONE2
    >>> p = delivery_profile(ARDRONE2, 0.3, 500.0, 8.0)
    >>> p.n_steps, round(p.energy_j / 3600, 2)  # 178.3 s; energy in Wh
    (179, 5.7)
    """
    mission = DeliveryMission() if mission is None else mission
    for name, value in (
        ("payload_kg", payload_kg),
        ("distance_m", distance_m),
        ("speed_mps", speed_mps),
    ):
        if np.ndim(value) != 0:
            raise ParameterError(f"{name} must be a scalar, got {value!r}")
    durations, powers, omegas, feasible = segment_table(
        af, payload_kg, distance_m, speed_mps, mission
    )
    if not feasible[0]:
        for j, name in enumerate(SEGMENT_NAMES):
            if omegas[0, j] > af.omega_max_rad_s and durations[0, j] > 0:
                raise InfeasibleError(
                    f"{name}: payload {float(payload_kg)} kg at {float(speed_mps)} m/s needs "
                    f"ω = {omegas[0, j]:.1f} rad/s > ω_max = {af.omega_max_rad_s} rad/s "
                    f"(airframe {af.name!r})"
                )
    power, _ = sample_segments(durations, powers, dt_s)
    vv = mission.vertical_speed_mps
    seg_speed = (vv, float(speed_mps), -vv, 0.0, vv, float(speed_mps), -vv)
    segments = tuple(
        Segment(
            name=name,
            duration_s=float(durations[0, j]),
            power_w=float(powers[0, j]),
            payload_kg=float(payload_kg) if _LOADED[j] else 0.0,
            speed_mps=seg_speed[j],
            omega_rad_s=float(omegas[0, j]),
        )
        for j, name in enumerate(SEGMENT_NAMES)
    )
    return PowerProfile(
        dt_s=float(dt_s),
        power_w=power[0],
        segments=segments,
        energy_j=float(np.sum(durations[0] * powers[0])),
        duration_s=float(durations[0].sum()),
    )
