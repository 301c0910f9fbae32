"""Route model of the seed paper (section V-B): a route is a list of constant segments.

A :class:`Segment` has a speed, a road slope and a driving time (the paper's ``v_i, θ_i, T_i``),
plus an optional constant acceleration for the speed ramps that :func:`route_from_points` can
insert between segments. Routes are built from

* points along the road (:func:`route_from_points`): distance, speed, altitude;
* CSV (:func:`parse_route_csv`, :func:`load_route_csv`), columns ``distance_m``,
  ``speed_limit_mps``, ``traffic_factor`` (0–1, the share of the limit traffic allows; optional,
  default 1) and ``altitude_m``; the speed of row *i* holds from its distance to the next row's;
* GPX with elevation (:func:`parse_route_gpx`, :func:`load_route_gpx`): track or route points;
  the speed comes from the point timestamps, or from ``default_speed_mps`` when there are none;
* explicit segments (:func:`route_from_dict`, the JSON form of :meth:`Route.to_dict`).

Discretisation (paper, section V-B): "we do not consider slope changes smaller than 5 % of the
maximum altitude variation of the route. Segments are then determined in correspondence of any
speed or slope change". Implemented as a Ramer–Douglas–Peucker simplification of the altitude
profile with a vertical tolerance of ``slope_tolerance_frac × (max altitude − min altitude)``:
bumps smaller than that are ignored, and every remaining knot and every speed change starts a
new segment. The slope of a piece is ``atan(Δh/Δd)``; ``distance_m`` is the distance along the
road (slopes of a few per cent make horizontal and along-road distances differ by < 0.5 %).

Speed ramps (optional, ``accel_mps2``): the paper's segments have constant speed and change it
instantly. With ``accel_mps2`` set, each segment is given a trapezoidal speed profile — the car
accelerates and brakes at that constant rate, starts and stops at rest (``start_stop``), and
never exceeds the segment's speed — computed with the standard forward/backward pass over the
segment boundaries, so a short segment may not reach its limit. The route keeps its length.
"""

from __future__ import annotations

import csv
import io
import itertools
import math
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from planner.errors import ParameterError
from planner.types import FloatArray

__all__ = [
    "CSV_COLUMNS",
    "Route",
    "Segment",
    "load_route_csv",
    "load_route_gpx",
    "parse_route_csv",
    "parse_route_gpx",
    "route_from_dict",
    "route_from_points",
    "simplify_altitude",
]

#: The CSV columns, in the order :func:`parse_route_csv` reads them.
CSV_COLUMNS: tuple[str, ...] = ("distance_m", "speed_limit_mps", "traffic_factor", "altitude_m")

#: The paper's threshold: slope changes below 5 % of the route's altitude range are ignored.
SLOPE_TOLERANCE_FRAC = 0.05


@dataclass(frozen=True, slots=True)
class Segment:
    """A stretch of road driven at constant slope and constant acceleration.

    Parameters
    ----------
    speed_mps : float
        Speed at the start of the segment (the speed of the whole segment when
        ``accel_mps2 == 0``). [m/s]
    slope_rad : float
        Road slope θ, positive uphill. [rad]
    duration_s : float
        Driving time T_i. [s]
    accel_mps2 : float
        Constant acceleration (negative: braking). [m/s²]
    """

    speed_mps: float
    slope_rad: float
    duration_s: float
    accel_mps2: float = 0.0

    def __post_init__(self) -> None:
        for key in ("speed_mps", "slope_rad", "duration_s", "accel_mps2"):
            value = getattr(self, key)
            if not (isinstance(value, int | float) and math.isfinite(value)):
                raise ParameterError(f"segment {key} must be a finite number, got {value!r}")
        if self.speed_mps < 0:
            raise ParameterError(f"segment speed_mps must be >= 0, got {self.speed_mps!r}")
        if self.duration_s <= 0:
            raise ParameterError(f"segment duration_s must be > 0, got {self.duration_s!r}")
        if abs(self.slope_rad) >= math.pi / 4:
            raise ParameterError(
                f"segment slope_rad must be within ±π/4 (±100 %), got {self.slope_rad!r}"
            )
        if self.end_speed_mps < -1e-9 * max(1.0, self.speed_mps):
            raise ParameterError(
                f"segment decelerates below zero speed (speed_mps={self.speed_mps}, "
                f"accel_mps2={self.accel_mps2}, duration_s={self.duration_s})"
            )
        if self.speed_mps == 0 and self.accel_mps2 <= 0:
            raise ParameterError("segment with speed_mps 0 must accelerate (accel_mps2 > 0)")

    @property
    def end_speed_mps(self) -> float:
        """Speed at the end of the segment. [m/s]"""
        return self.speed_mps + self.accel_mps2 * self.duration_s

    @property
    def distance_m(self) -> float:
        """Distance driven in the segment, ``v·T + a·T²/2``. [m]"""
        return self.speed_mps * self.duration_s + 0.5 * self.accel_mps2 * self.duration_s**2

    def to_dict(self) -> dict[str, float]:
        """JSON-safe dict (``speed_mps``, ``slope_rad``, ``duration_s``, ``accel_mps2``)."""
        return {
            "speed_mps": self.speed_mps,
            "slope_rad": self.slope_rad,
            "duration_s": self.duration_s,
            "accel_mps2": self.accel_mps2,
        }


@dataclass(frozen=True, slots=True)
class Route:
    """A route: an ordered, non-empty tuple of :class:`Segment`.

    Parameters
    ----------
    segments : tuple of Segment
        The segments in driving order.
    name : str
        Display name.
    source : str
        Where the route came from (file, construction), for provenance.
    """

    segments: tuple[Segment, ...]
    name: str = ""
    source: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.segments, tuple) or not self.segments:
            raise ParameterError("route segments must be a non-empty tuple of Segment")
        for i, seg in enumerate(self.segments):
            if not isinstance(seg, Segment):
                raise ParameterError(f"route segments[{i}] must be a Segment, got {seg!r}")

    @property
    def distance_m(self) -> float:
        """Length of the route. [m]"""
        return float(sum(s.distance_m for s in self.segments))

    @property
    def duration_s(self) -> float:
        """Driving time of the route. [s]"""
        return float(sum(s.duration_s for s in self.segments))

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dict: ``name``, ``source`` and ``segments`` (list of segment dicts)."""
        return {
            "name": self.name,
            "source": self.source,
            "segments": [s.to_dict() for s in self.segments],
        }


def route_from_dict(
    data: Mapping[str, Any],
    *,
    slope_tolerance_frac: float = SLOPE_TOLERANCE_FRAC,
    accel_mps2: float | None = None,
    start_stop: bool = True,
) -> Route:
    """Build a :class:`Route` from its JSON form: explicit segments, or points to discretise.

    ``{"name": ..., "source": ..., "segments": [...]}``: each segment gives ``speed_mps``,
    ``duration_s`` or ``distance_m`` (one of the two), and optionally ``slope_rad`` *or*
    ``slope_frac`` (rise over run, tan θ) and ``accel_mps2``; used as given.

    ``{"name": ..., "points": [...]}``: each point gives ``distance_m``, ``speed_limit_mps``,
    ``altitude_m`` and optionally ``traffic_factor`` (0–1, default 1), as the CSV columns; the
    points are discretised by :func:`route_from_points` with the keyword options.

    Raises
    ------
    ParameterError
        Naming the segment or point index and field.
    """
    if not isinstance(data, Mapping):
        raise ParameterError(f"route must be a mapping, got {type(data).__name__}")
    name, source = str(data.get("name", "")), str(data.get("source", ""))
    if ("segments" in data) == ("points" in data):
        raise ParameterError("route: give exactly one of segments and points")
    key = "segments" if "segments" in data else "points"
    raw = data[key]
    if not isinstance(raw, Sequence) or isinstance(raw, str) or not raw:
        raise ParameterError(f"route {key} must be a non-empty list")
    if key == "points":
        return _route_from_point_dicts(
            raw,
            slope_tolerance_frac=slope_tolerance_frac,
            accel_mps2=accel_mps2,
            start_stop=start_stop,
            name=name,
            source=source,
        )
    segments = []
    allowed = {"speed_mps", "slope_rad", "slope_frac", "duration_s", "distance_m", "accel_mps2"}
    for i, item in enumerate(raw):
        if not isinstance(item, Mapping):
            raise ParameterError(f"segments[{i}] must be a mapping")
        unknown = sorted(set(item) - allowed)
        if unknown:
            raise ParameterError(f"segments[{i}]: unknown field(s) {unknown}")
        try:
            segments.append(_segment_from_mapping(item))
        except ParameterError as exc:
            raise ParameterError(f"segments[{i}]: {exc}") from None
    return Route(tuple(segments), name=name, source=source)


def _route_from_point_dicts(raw: Sequence[Any], **options: Any) -> Route:
    cols: dict[str, list[float]] = {c: [] for c in CSV_COLUMNS}
    for i, item in enumerate(raw):
        if not isinstance(item, Mapping):
            raise ParameterError(f"points[{i}] must be a mapping")
        unknown = sorted(set(item) - set(CSV_COLUMNS))
        if unknown:
            raise ParameterError(f"points[{i}]: unknown field(s) {unknown}")
        for c in CSV_COLUMNS:
            value = item.get(c, 1.0 if c == "traffic_factor" else None)
            if value is None or isinstance(value, bool) or not isinstance(value, int | float):
                raise ParameterError(f"points[{i}]: {c} must be a number, got {value!r}")
            cols[c].append(float(value))
        if not 0 <= cols["traffic_factor"][-1] <= 1:
            raise ParameterError(f"points[{i}]: traffic_factor must be in [0, 1]")
        if cols["speed_limit_mps"][-1] < 0:
            raise ParameterError(f"points[{i}]: speed_limit_mps must be >= 0")
    speed = np.asarray(cols["speed_limit_mps"]) * np.asarray(cols["traffic_factor"])
    return route_from_points(cols["distance_m"], speed, cols["altitude_m"], **options)


def _segment_from_mapping(item: Mapping[str, Any]) -> Segment:
    def num(key: str, default: float | None = None) -> float:
        value = item.get(key, default)
        if value is None or isinstance(value, bool) or not isinstance(value, int | float):
            raise ParameterError(f"{key} must be a number, got {value!r}")
        return float(value)

    speed = num("speed_mps")
    accel = num("accel_mps2", 0.0)
    if "slope_rad" in item and "slope_frac" in item:
        raise ParameterError("give slope_rad or slope_frac, not both")
    slope = math.atan(num("slope_frac")) if "slope_frac" in item else num("slope_rad", 0.0)
    if ("duration_s" in item) == ("distance_m" in item):
        raise ParameterError("give exactly one of duration_s and distance_m")
    if "duration_s" in item:
        duration = num("duration_s")
    else:
        distance = num("distance_m")
        if distance <= 0:
            raise ParameterError(f"distance_m must be > 0, got {distance!r}")
        if accel == 0:
            if speed <= 0:
                raise ParameterError(f"speed_mps must be > 0, got {speed!r}")
            duration = distance / speed
        else:
            disc = speed**2 + 2 * accel * distance
            if disc < 0:
                raise ParameterError("the segment stops before covering distance_m")
            duration = (math.sqrt(disc) - speed) / accel
    return Segment(speed_mps=speed, slope_rad=slope, duration_s=duration, accel_mps2=accel)


def simplify_altitude(
    distance_m: FloatArray, altitude_m: FloatArray, tolerance_m: float
) -> list[int]:
    """Knots of the Ramer–Douglas–Peucker simplification of an altitude profile.

    Keeps the first and last points and every point whose altitude deviates by more than
    ``tolerance_m`` from the straight line between the knots around it (vertical distance).

    Parameters
    ----------
    distance_m : array (n,)
        Strictly increasing distances along the route. [m]
    altitude_m : array (n,)
        Altitudes. [m]
    tolerance_m : float
        Largest ignored deviation (≥ 0). [m]

    Returns
    -------
    list of int
        Sorted indices of the kept points.

    Examples
    --------
    >>> simplify_altitude(np.array([0.0, 1.0, 2.0, 3.0]), np.array([0.0, 0.1, 5.0, 5.0]), 1.0)
    [0, 1, 2, 3]
    >>> simplify_altitude(np.array([0.0, 1.0, 2.0]), np.array([0.0, 0.4, 0.0]), 1.0)
    [0, 2]
    """
    n = len(distance_m)
    if n <= 2:
        return list(range(n))
    keep = np.zeros(n, dtype=bool)
    keep[0] = keep[-1] = True
    stack = [(0, n - 1)]
    while stack:
        lo, hi = stack.pop()
        if hi - lo < 2:
            continue
        d = distance_m[lo : hi + 1]
        h = altitude_m[lo : hi + 1]
        line = h[0] + (h[-1] - h[0]) * (d - d[0]) / (d[-1] - d[0])
        dev = np.abs(h - line)
        k = int(np.argmax(dev))
        if dev[k] > tolerance_m:
            keep[lo + k] = True
            stack.append((lo, lo + k))
            stack.append((lo + k, hi))
    return [int(i) for i in np.flatnonzero(keep)]


def _as_1d(name: str, values: Iterable[float] | FloatArray) -> FloatArray:
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a sequence of numbers") from None
    if arr.ndim != 1:
        raise ParameterError(f"{name} must be one-dimensional, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name} must be finite (no NaN/inf)")
    return arr


def route_from_points(
    distance_m: Iterable[float] | FloatArray,
    speed_mps: Iterable[float] | FloatArray,
    altitude_m: Iterable[float] | FloatArray,
    *,
    slope_tolerance_frac: float = SLOPE_TOLERANCE_FRAC,
    accel_mps2: float | None = None,
    start_stop: bool = True,
    name: str = "",
    source: str = "",
) -> Route:
    """Discretise points along a road into a :class:`Route` (seed section V-B).

    Parameters
    ----------
    distance_m : array (n,)
        Strictly increasing distances along the road, n ≥ 2. [m]
    speed_mps : array (n,)
        Driving speed from point *i* to point *i+1* (speed limit × traffic factor); the last
        value is not used. Must be > 0 on every stretch. [m/s]
    altitude_m : array (n,)
        Altitude of each point. [m]
    slope_tolerance_frac : float
        Slope changes whose altitude effect is below this fraction of the route's altitude
        range are ignored (the paper: 0.05). [-]
    accel_mps2 : float or None
        None (the paper): constant-speed segments, instant speed changes. A value > 0 inserts
        trapezoidal speed ramps at that acceleration/deceleration (module notes). [m/s²]
    start_stop : bool
        With ramps: start from and stop at rest.
    name, source : str
        Stored on the route.

    Returns
    -------
    Route
        A new segment at every speed change and at every knot of the simplified altitude.

    Raises
    ------
    ParameterError
        On mismatched lengths, non-increasing distances, non-positive speeds, bad options.
    """
    d = _as_1d("distance_m", distance_m)
    v = _as_1d("speed_mps", speed_mps)
    h = _as_1d("altitude_m", altitude_m)
    if not (len(d) == len(v) == len(h)):
        raise ParameterError(
            f"distance_m, speed_mps and altitude_m must have equal lengths, got "
            f"{len(d)}, {len(v)}, {len(h)}"
        )
    if len(d) < 2:
        raise ParameterError("a route needs at least 2 points")
    if np.any(np.diff(d) <= 0):
        i = int(np.flatnonzero(np.diff(d) <= 0)[0]) + 1
        raise ParameterError(f"distance_m must be strictly increasing (point {i})")
    if np.any(v[:-1] <= 0):
        i = int(np.flatnonzero(v[:-1] <= 0)[0])
        raise ParameterError(f"speed_mps must be > 0 on every stretch (point {i})")
    if not (
        isinstance(slope_tolerance_frac, int | float)
        and math.isfinite(slope_tolerance_frac)
        and 0 <= slope_tolerance_frac < 1
    ):
        raise ParameterError(
            f"slope_tolerance_frac must be in [0, 1), got {slope_tolerance_frac!r}"
        )
    if accel_mps2 is not None and not (
        isinstance(accel_mps2, int | float) and math.isfinite(accel_mps2) and accel_mps2 > 0
    ):
        raise ParameterError(f"accel_mps2 must be None or a number > 0, got {accel_mps2!r}")

    tolerance_m = slope_tolerance_frac * float(np.max(h) - np.min(h))
    knots = simplify_altitude(d, h, tolerance_m)
    slope_of_point = np.empty(len(d) - 1)
    for a, b in itertools.pairwise(knots):
        grade = (h[b] - h[a]) / (d[b] - d[a])
        if abs(grade) >= 1:
            raise ParameterError(
                f"altitude_m: the slope from point {a} to point {b} is {100 * grade:.0f} %, "
                "steeper than 100 %"
            )
        slope_of_point[a:b] = math.atan(grade)
    breaks = set(knots)
    breaks.update(int(i) for i in np.flatnonzero(np.diff(v[:-1]) != 0) + 1)
    bounds = sorted(breaks)
    pieces = [
        (float(d[b] - d[a]), float(v[a]), float(slope_of_point[a]))
        for a, b in itertools.pairwise(bounds)
    ]
    if accel_mps2 is None:
        segs = tuple(Segment(vi, th, length / vi) for length, vi, th in pieces)
    else:
        segs = _trapezoid_segments(pieces, float(accel_mps2), start_stop)
    return Route(segs, name=name, source=source)


def _trapezoid_segments(
    pieces: list[tuple[float, float, float]], accel: float, start_stop: bool
) -> tuple[Segment, ...]:
    """Speed ramps: boundary speeds by forward/backward passes, then a trapezoid per piece."""
    n = len(pieces)
    lengths = [p[0] for p in pieces]
    limits = [p[1] for p in pieces]
    u = [0.0] * (n + 1)  # speed at each boundary
    u[0] = 0.0 if start_stop else limits[0]
    u[n] = 0.0 if start_stop else limits[-1]
    for i in range(1, n):
        u[i] = min(limits[i - 1], limits[i])
    for i in range(1, n + 1):  # forward: can accelerate to it
        u[i] = min(u[i], math.sqrt(u[i - 1] ** 2 + 2 * accel * lengths[i - 1]))
    for i in range(n - 1, -1, -1):  # backward: can brake from it
        u[i] = min(u[i], math.sqrt(u[i + 1] ** 2 + 2 * accel * lengths[i]))
    out: list[Segment] = []
    for i, (length, limit, slope) in enumerate(pieces):
        u0, u1 = u[i], u[i + 1]
        peak = min(limit, math.sqrt((u0**2 + u1**2 + 2 * accel * length) / 2))
        d_acc = (peak**2 - u0**2) / (2 * accel)
        d_dec = (peak**2 - u1**2) / (2 * accel)
        cruise = length - d_acc - d_dec
        if peak - u0 > 1e-9:
            out.append(Segment(u0, slope, (peak - u0) / accel, accel))
        if cruise > 1e-6 * length:
            out.append(Segment(peak, slope, cruise / peak))
        if peak - u1 > 1e-9:
            out.append(Segment(peak, slope, (peak - u1) / accel, -accel))
    return tuple(out)


def parse_route_csv(
    text: str,
    *,
    slope_tolerance_frac: float = SLOPE_TOLERANCE_FRAC,
    accel_mps2: float | None = None,
    start_stop: bool = True,
    name: str = "",
    source: str = "",
) -> Route:
    """Parse route CSV text (columns of :data:`CSV_COLUMNS`) into a :class:`Route`.

    ``speed = speed_limit_mps × traffic_factor``; ``traffic_factor`` may be omitted (1).
    Lines starting with ``#`` are comments. Options as :func:`route_from_points`.

    Raises
    ------
    ParameterError
        Naming the missing column, or the line and column of a bad value.
    """
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    reader = csv.DictReader(io.StringIO("\n".join(lines)))
    header = [c.strip() for c in (reader.fieldnames or [])]
    required = ("distance_m", "speed_limit_mps", "altitude_m")
    missing = [c for c in required if c not in header]
    if missing:
        raise ParameterError(
            f"route CSV: missing column(s) {missing}; expected {list(CSV_COLUMNS)}, got {header}"
        )
    has_traffic = "traffic_factor" in header
    cols: dict[str, list[float]] = {c: [] for c in CSV_COLUMNS}
    for row_no, row in enumerate(reader, start=2):
        clean = {(k or "").strip(): (val or "").strip() for k, val in row.items()}
        for c in CSV_COLUMNS:
            if c == "traffic_factor" and not has_traffic:
                cols[c].append(1.0)
                continue
            try:
                cols[c].append(float(clean[c]))
            except (KeyError, ValueError):
                raise ParameterError(
                    f"route CSV data row {row_no - 1}: {c} must be a number, got {clean.get(c)!r}"
                ) from None
    tf = np.asarray(cols["traffic_factor"])
    if np.any((tf < 0) | (tf > 1)):
        i = int(np.flatnonzero((tf < 0) | (tf > 1))[0]) + 1
        raise ParameterError(f"route CSV data row {i}: traffic_factor must be in [0, 1]")
    limit = np.asarray(cols["speed_limit_mps"])
    if np.any(limit < 0):
        raise ParameterError("route CSV: speed_limit_mps must be >= 0")
    return route_from_points(
        cols["distance_m"],
        limit * tf,
        cols["altitude_m"],
        slope_tolerance_frac=slope_tolerance_frac,
        accel_mps2=accel_mps2,
        start_stop=start_stop,
        name=name,
        source=source,
    )


def load_route_csv(path: str | Path, **options: Any) -> Route:
    """Read a route CSV file (see :func:`parse_route_csv`; options are passed on)."""
    p = Path(path)
    options.setdefault("name", p.stem)
    options.setdefault("source", str(p))
    return parse_route_csv(p.read_text(encoding="utf-8"), **options)


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def parse_route_gpx(
    text: str,
    *,
    default_speed_mps: float | None = None,
    speed_resolution_mps: float = 1.0,
    slope_tolerance_frac: float = SLOPE_TOLERANCE_FRAC,
    accel_mps2: float | None = None,
    start_stop: bool = True,
    name: str = "",
    source: str = "",
) -> Route:
    """Parse GPX text with elevation (``<trkpt>`` or ``<rtept>`` with ``<ele>``) into a Route.

    Distances are WGS-84 geodesic distances between consecutive points (geographiclib). The
    speed of each stretch is distance/time from the points' ``<time>`` when every point has
    one, rounded to ``speed_resolution_mps`` (so that timing noise does not create a segment
    per point); otherwise ``default_speed_mps``. Consecutive duplicate points are dropped.

    Raises
    ------
    ParameterError
        If the XML is malformed, a point lacks ``ele``, or there is no speed source.
    """
    from geographiclib.geodesic import Geodesic

    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ParameterError(f"route GPX: not well-formed XML ({exc})") from None
    pts = [el for el in root.iter() if _local(el.tag) in ("trkpt", "rtept")]
    if len(pts) < 2:
        raise ParameterError("route GPX: needs at least 2 trkpt/rtept points")
    lat, lon, ele, times = [], [], [], []
    for i, el in enumerate(pts):
        try:
            lat.append(float(el.attrib["lat"]))
            lon.append(float(el.attrib["lon"]))
        except (KeyError, ValueError):
            raise ParameterError(f"route GPX point {i}: lat/lon missing or not a number") from None
        children = {_local(c.tag): (c.text or "").strip() for c in el}
        try:
            ele.append(float(children["ele"]))
        except (KeyError, ValueError):
            raise ParameterError(f"route GPX point {i}: <ele> missing or not a number") from None
        t = children.get("time")
        times.append(_parse_time(t, i) if t else None)
    if not all(-90 <= x <= 90 for x in lat) or not all(-180 <= x <= 180 for x in lon):
        raise ParameterError("route GPX: lat must be in [-90, 90] and lon in [-180, 180]")
    geod = Geodesic.WGS84
    step = [
        float(geod.Inverse(lat[i], lon[i], lat[i + 1], lon[i + 1], Geodesic.DISTANCE)["s12"])
        for i in range(len(lat) - 1)
    ]
    keep = [0] + [i + 1 for i, s in enumerate(step) if s > 0.01]
    dist = np.concatenate([[0.0], np.cumsum([s for s in step if s > 0.01])])
    alt = np.asarray([ele[i] for i in keep])
    kept_times = [times[i] for i in keep]
    if all(t is not None for t in kept_times):
        if not (isinstance(speed_resolution_mps, int | float) and speed_resolution_mps > 0):
            raise ParameterError(f"speed_resolution_mps must be > 0, got {speed_resolution_mps!r}")
        secs = np.asarray([t.timestamp() for t in kept_times if t is not None])
        dt = np.diff(secs)
        if np.any(dt <= 0):
            raise ParameterError("route GPX: point times must be strictly increasing")
        raw = np.diff(dist) / dt
        speed = np.maximum(np.round(raw / speed_resolution_mps), 1.0) * speed_resolution_mps
        speed = np.append(speed, speed[-1])
    elif default_speed_mps is not None:
        if not (isinstance(default_speed_mps, int | float) and default_speed_mps > 0):
            raise ParameterError(f"default_speed_mps must be > 0, got {default_speed_mps!r}")
        speed = np.full(len(dist), float(default_speed_mps))
    else:
        raise ParameterError(
            "route GPX: points carry no <time>; give default_speed_mps for the driving speed"
        )
    return route_from_points(
        dist,
        speed,
        alt,
        slope_tolerance_frac=slope_tolerance_frac,
        accel_mps2=accel_mps2,
        start_stop=start_stop,
        name=name,
        source=source,
    )


def _parse_time(text: str, i: int) -> datetime:
    try:
        t = datetime.fromisoformat(text.replace("Z", "+00:00"))
    except ValueError:
        raise ParameterError(f"route GPX point {i}: bad <time> {text!r}") from None
    if t.tzinfo is None:
        raise ParameterError(f"route GPX point {i}: <time> needs a time zone, got {text!r}")
    return t


def load_route_gpx(path: str | Path, **options: Any) -> Route:
    """Read a GPX file (see :func:`parse_route_gpx`; options are passed on)."""
    p = Path(path)
    options.setdefault("name", p.stem)
    options.setdefault("source", str(p))
    return parse_route_gpx(p.read_text(encoding="utf-8"), **options)
