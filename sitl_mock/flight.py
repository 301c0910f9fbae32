"""Flight kinematics: straight legs on the WGS-84 ellipsoid with speed and acceleration limits.

The vehicle is a point mass that moves along a geodesic (``geographiclib``) toward a target
at a limited ground speed and, independently, toward a target altitude at a limited climb or
descent rate. Each axis follows a trapezoidal speed profile (accelerate at ``a`` up to the
limit, brake so as to stop at the target: v ≤ sqrt(2·a·d)). Within a simulation step every
phase change (end of acceleration, arrival) is resolved exactly in time, so energy integrals
do not depend on the step length when the accelerations are large.

Each primitive's ``advance(ctx, tau_s)`` moves the body for at most ``tau_s`` and returns the
time it used and whether it has finished; it reports every piece of motion to
``ctx.account(duration_s, groundspeed_mps, course_deg, climb_mps)`` for the power integral.
"""

from __future__ import annotations

import itertools
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Protocol

from geographiclib.geodesic import Geodesic

GEOD = Geodesic.WGS84
G_MPS2 = 9.80665
ARRIVE_M = 1e-3  # distance treated as arrived (numerical threshold) [m]


@dataclass
class Body:
    """Kinematic state (alt above home, climb positive up)."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0
    groundspeed_mps: float = 0.0
    course_deg: float = 0.0
    climb_mps: float = 0.0


class FlightContext(Protocol):
    body: Body

    def account(
        self, duration_s: float, groundspeed_mps: float, course_deg: float, climb_mps: float
    ) -> None: ...


@dataclass(frozen=True, slots=True)
class _Piece:
    duration_s: float
    v0: float
    v1: float


def _profile(v: float, d: float, vmax: float, a: float) -> list[_Piece]:
    """Rest-at-target speed profile from speed ``v`` over distance ``d`` (constant-accel pieces).

    Accelerate (or slow down) at ``a`` toward ``vmax``, cruise, brake at ``a`` to stop exactly
    at the target; a triangle profile when the distance is too short to reach ``vmax``; a
    harder stop (2·d/v) when already inside the braking distance.
    """
    pieces: list[_Piece] = []
    if v > vmax:  # slow down to the new limit first
        t = (v - vmax) / a
        s = 0.5 * (v + vmax) * t
        if s + vmax * vmax / (2 * a) <= d:
            pieces.append(_Piece(t, v, vmax))
            d -= s
            v = vmax
    if d <= v * v / (2 * a):  # inside the braking distance: stop at the target
        pieces.append(_Piece(2 * d / v if v > 0 else 0.0, v, 0.0))
        return pieces
    if v < vmax:
        t_acc = (vmax - v) / a
        s_acc = 0.5 * (v + vmax) * t_acc
        if s_acc + vmax * vmax / (2 * a) <= d:
            pieces.append(_Piece(t_acc, v, vmax))
            d -= s_acc
            v = vmax
        else:  # triangle: accelerate until the braking curve, then brake
            t_p = (-v + math.sqrt(0.5 * v * v + a * d)) / a
            vp = v + a * t_p
            pieces.append(_Piece(t_p, v, vp))
            d -= 0.5 * (v + vp) * t_p
            pieces.append(_Piece(2 * d / vp if vp > 0 else 0.0, vp, 0.0))
            return pieces
    cruise = d - v * v / (2 * a)
    if cruise > 0:
        pieces.append(_Piece(cruise / v, v, v))
    pieces.append(_Piece(v / a, v, 0.0))
    return pieces


def _axis(
    v: float, d: float, vmax: float, a: float, tau: float
) -> tuple[list[_Piece], float, float | None, float]:
    """1-D motion toward a target ``d`` ahead, from speed ``v`` ≥ 0, for at most ``tau``.

    Returns (pieces, distance moved, arrival time or None, speed at the end).
    """
    if d <= ARRIVE_M:
        return [], d, 0.0, 0.0
    vmax = max(vmax, 1e-3)
    a = max(a, 1e-3)
    out: list[_Piece] = []
    t = 0.0
    dist = 0.0
    for p in _profile(max(v, 0.0), d, vmax, a):
        if t + p.duration_s <= tau:
            out.append(p)
            t += p.duration_s
            dist += 0.5 * (p.v0 + p.v1) * p.duration_s
            continue
        rem = tau - t
        frac = rem / p.duration_s if p.duration_s > 0 else 0.0
        v_cut = p.v0 + (p.v1 - p.v0) * frac
        out.append(_Piece(rem, p.v0, v_cut))
        dist += 0.5 * (p.v0 + v_cut) * rem
        return out, min(dist, d), None, v_cut
    return out, d, t, 0.0


def _speed_at(pieces: list[_Piece], t: float) -> float:
    start = 0.0
    for p in pieces:
        if t <= start + p.duration_s:
            if p.duration_s <= 0:
                return p.v1
            return p.v0 + (p.v1 - p.v0) * (t - start) / p.duration_s
        start += p.duration_s
    return 0.0


def _breaks(pieces: list[_Piece]) -> list[float]:
    out, t = [], 0.0
    for p in pieces:
        t += p.duration_s
        out.append(t)
    return out


class Primitive(ABC):
    """One flight manoeuvre; ``advance`` returns (time used [s], finished)."""

    @abstractmethod
    def advance(self, ctx: FlightContext, tau_s: float) -> tuple[float, bool]: ...


class GoTo(Primitive):
    """Fly to (lat, lon, alt above home); speeds and accelerations are read at every step.

    ``limits()`` returns (groundspeed max, climb max, descent max, horizontal acceleration,
    vertical acceleration) [m/s, m/s²].
    """

    def __init__(self, lat_deg: float, lon_deg: float, alt_m: float, limits: Limits) -> None:
        self.lat_deg, self.lon_deg, self.alt_m = lat_deg, lon_deg, alt_m
        self.limits = limits

    def advance(self, ctx: FlightContext, tau_s: float) -> tuple[float, bool]:
        b = ctx.body
        inv = GEOD.Inverse(b.lat_deg, b.lon_deg, self.lat_deg, self.lon_deg)
        d = float(inv["s12"])
        azi = float(inv["azi1"]) if d > ARRIVE_M else b.course_deg
        vh_max, vup, vdn, ah, az = self.limits()
        dz = self.alt_m - b.alt_m
        # keep the along-track speed if still heading the same way
        v_h0 = b.groundspeed_mps if abs(((azi - b.course_deg + 180) % 360) - 180) < 45 else 0.0
        v_z0 = max(b.climb_mps * math.copysign(1.0, dz), 0.0) if abs(dz) > ARRIVE_M else 0.0
        hp, hs, ht, hv = _axis(v_h0, d, vh_max, ah, tau_s)
        vp, vs, vt, vv = _axis(v_z0, abs(dz), vup if dz > 0 else vdn, az, tau_s)
        arrived = ht is not None and vt is not None
        used = max(ht or 0.0, vt or 0.0) if arrived else tau_s
        # energy: integrate piecewise over the union of phase boundaries
        cuts = sorted({0.0, used, *[t for t in _breaks(hp) + _breaks(vp) if 0.0 < t < used]})
        sign = 1.0 if dz >= 0 else -1.0
        for t0, t1 in itertools.pairwise(cuts):
            if t1 - t0 <= 0:
                continue
            tm = 0.5 * (t0 + t1)
            ctx.account(t1 - t0, _speed_at(hp, tm), azi, sign * _speed_at(vp, tm))
        # move
        if hs > 0:
            if ht is not None:
                b.lat_deg, b.lon_deg = self.lat_deg, self.lon_deg
            else:
                direct = GEOD.Direct(b.lat_deg, b.lon_deg, azi, hs)
                b.lat_deg, b.lon_deg = float(direct["lat2"]), float(direct["lon2"])
        b.alt_m = self.alt_m if vt is not None else b.alt_m + sign * vs
        b.groundspeed_mps = 0.0 if ht is not None else hv
        b.course_deg = azi
        b.climb_mps = 0.0 if vt is not None else sign * vv
        return used, arrived


class Brake(Primitive):
    """Slow to a stop along the course flown, at the horizontal acceleration of ``limits()``
    (the climb rate is held at 0)."""

    def __init__(self, limits: Limits) -> None:
        self.limits = limits

    def advance(self, ctx: FlightContext, tau_s: float) -> tuple[float, bool]:
        b = ctx.body
        v = b.groundspeed_mps
        a = max(self.limits()[3], 1e-3)
        if v <= 0.0:
            b.groundspeed_mps = 0.0
            return 0.0, True
        used = min(tau_s, v / a)
        v1 = max(v - a * used, 0.0)
        s = 0.5 * (v + v1) * used
        b.climb_mps = 0.0
        ctx.account(used, 0.5 * (v + v1), b.course_deg, 0.0)
        direct = GEOD.Direct(b.lat_deg, b.lon_deg, b.course_deg, s)
        b.lat_deg, b.lon_deg = float(direct["lat2"]), float(direct["lon2"])
        b.groundspeed_mps = v1
        return used, v1 <= 0.0


class Limits(Protocol):
    def __call__(self) -> tuple[float, float, float, float, float]: ...


class Wait(Primitive):
    """Stay (hover in the air, idle on the ground) for ``duration_s`` (inf = until replaced)."""

    def __init__(self, duration_s: float) -> None:
        self.remaining_s = duration_s

    def advance(self, ctx: FlightContext, tau_s: float) -> tuple[float, bool]:
        b = ctx.body
        used = min(tau_s, self.remaining_s)
        b.groundspeed_mps, b.climb_mps = 0.0, 0.0
        if used > 0:
            ctx.account(used, 0.0, b.course_deg, 0.0)
        self.remaining_s -= used
        return used, self.remaining_s <= 1e-9


class Fall(Primitive):
    """Unpowered fall (motors stopped) until the ground; drag neglected."""

    def advance(self, ctx: FlightContext, tau_s: float) -> tuple[float, bool]:
        b = ctx.body
        v0 = -b.climb_mps  # downward speed
        h = b.alt_m
        # h = v0 t + ½ g t²
        t_hit = (-v0 + math.sqrt(v0 * v0 + 2.0 * G_MPS2 * max(h, 0.0))) / G_MPS2
        used = min(tau_s, t_hit)
        hit = used >= t_hit - 1e-12
        b.alt_m = 0.0 if hit else max(0.0, h - (v0 * used + 0.5 * G_MPS2 * used * used))
        b.climb_mps = -(v0 + G_MPS2 * used)
        b.groundspeed_mps = 0.0
        ctx.account(used, 0.0, b.course_deg, b.climb_mps)
        return used, hit
