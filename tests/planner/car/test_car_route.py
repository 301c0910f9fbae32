"""Route model (seed section V-B): builders, the 5 % discretisation, speed ramps, power profile."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.car.power import MODEL_S, traction_power_w
from planner.car.profile import route_power_profile
from planner.car.route import (
    Route,
    Segment,
    load_route_csv,
    parse_route_csv,
    parse_route_gpx,
    route_from_dict,
    route_from_points,
    simplify_altitude,
)
from planner.errors import InfeasibleError, ParameterError


def test_simplify_altitude_keeps_only_deviations_above_tolerance() -> None:
    d = np.linspace(0.0, 10_000.0, 101)
    ramp = 0.02 * d  # a straight 2 % climb: only the end points are knots
    assert simplify_altitude(d, ramp, 1.0) == [0, 100]
    bump = ramp + 8.0 * np.exp(-0.5 * ((d - 5000.0) / 300.0) ** 2)
    assert simplify_altitude(d, bump, 10.0) == [0, 100]  # 8 m < 10 m: ignored
    kept = simplify_altitude(d, bump, 5.0)
    assert 50 in kept and len(kept) > 2  # 8 m > 5 m: the bump's top is a knot


def test_five_percent_rule_uses_the_route_altitude_range() -> None:
    # Altitude range 200 m (0 → 200 m climb) → tolerance 10 m (paper: 5 % of the range).
    d = np.linspace(0.0, 20_000.0, 201)
    base = np.clip((d - 5000.0) / 10_000.0, 0.0, 1.0) * 200.0
    small = base + 8.0 * np.exp(-0.5 * ((d - 17_500.0) / 400.0) ** 2)
    big = base + 12.0 * np.exp(-0.5 * ((d - 17_500.0) / 400.0) ** 2)
    v = np.full(d.size, 25.0)
    r_small = route_from_points(d, v, small)
    r_big = route_from_points(d, v, big)
    # flat, climb, flat: 3 segments; the 12 m bump adds its up and down slopes
    assert len(r_small.segments) == 3
    assert len(r_big.segments) > 3
    np.testing.assert_allclose(
        [math.tan(s.slope_rad) for s in r_small.segments], [0.0, 0.02, 0.0], atol=2e-3
    )
    # with the tolerance switched off every ripple is a new slope
    assert len(route_from_points(d, v, small, slope_tolerance_frac=0.0).segments) > 10


def test_segments_at_every_speed_change_with_durations_length_over_speed() -> None:
    d = np.array([0.0, 1000.0, 3000.0, 4000.0, 6000.0])
    v = np.array([20.0, 20.0, 10.0, 25.0, 25.0])  # last value unused
    h = np.zeros(5)
    r = route_from_points(d, v, h)
    assert [s.speed_mps for s in r.segments] == [20.0, 10.0, 25.0]
    np.testing.assert_allclose(
        [s.duration_s for s in r.segments], [3000 / 20, 1000 / 10, 2000 / 25]
    )
    assert r.distance_m == pytest.approx(6000.0)
    assert r.duration_s == pytest.approx(150 + 100 + 80)
    assert all(s.slope_rad == 0 and s.accel_mps2 == 0 for s in r.segments)


def test_impossible_slope_names_the_points() -> None:
    with pytest.raises(ParameterError, match="point 0 to point 1 is 150 %"):
        route_from_points([0.0, 10.0], [20.0, 20.0], [0.0, 15.0])


def test_slope_is_atan_rise_over_run() -> None:
    r = route_from_points([0.0, 1000.0, 2000.0], [20.0, 20.0, 20.0], [100.0, 150.0, 100.0])
    np.testing.assert_allclose(
        [s.slope_rad for s in r.segments], [math.atan(0.05), math.atan(-0.05)]
    )


def test_trapezoid_ramps_keep_the_length_and_match_closed_form_time() -> None:
    # One 2 km piece at 20 m/s from and to rest with a = 1 m/s²: T = L/v + v/a = 100 + 20 s.
    r = route_from_points([0.0, 2000.0], [20.0, 20.0], [0.0, 0.0], accel_mps2=1.0)
    assert [s.accel_mps2 for s in r.segments] == [1.0, 0.0, -1.0]
    assert r.distance_m == pytest.approx(2000.0, rel=1e-12)
    assert r.duration_s == pytest.approx(120.0, rel=1e-12)
    # A piece too short to reach its limit: triangle with peak √(a·L) = √(1·100) = 10 m/s.
    short = route_from_points([0.0, 100.0], [30.0, 30.0], [0.0, 0.0], accel_mps2=1.0)
    assert [s.accel_mps2 for s in short.segments] == [1.0, -1.0]
    assert short.segments[1].speed_mps == pytest.approx(10.0)
    assert short.duration_s == pytest.approx(20.0)


def test_ramps_between_limits_brake_before_a_slower_piece() -> None:
    # 30 → 10 m/s: the braking ramp (30² − 10²)/(2·1) = 400 m lies at the end of the first piece.
    r = route_from_points(
        [0.0, 2000.0, 4000.0], [30.0, 10.0, 10.0], [0.0] * 3, accel_mps2=1.0, start_stop=False
    )
    kinds = [(s.speed_mps, s.accel_mps2) for s in r.segments]
    assert kinds == [(30.0, 0.0), (30.0, -1.0), (10.0, 0.0)]
    assert r.segments[1].distance_m == pytest.approx(400.0)
    assert r.distance_m == pytest.approx(4000.0)


CSV = """# a comment
distance_m,speed_limit_mps,traffic_factor,altitude_m
0,36.0,0.5,10
1000,36.0,0.5,20
2000,25.0,1.0,30
3000,25.0,1.0,30
"""


def test_csv_speed_is_limit_times_traffic() -> None:
    r = parse_route_csv(CSV, name="x")
    assert [s.speed_mps for s in r.segments] == [18.0, 25.0]
    assert r.segments[0].duration_s == pytest.approx(2000 / 18)
    assert r.distance_m == pytest.approx(3000.0)
    assert r.name == "x"


def test_csv_traffic_factor_is_optional(tmp_path: Path) -> None:
    path = tmp_path / "r.csv"
    path.write_text("distance_m,speed_limit_mps,altitude_m\n0,20,0\n500,20,0\n")
    r = load_route_csv(path)
    assert r.name == "r" and r.segments[0].speed_mps == 20.0


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("distance_m,speed_limit_mps\n0,1\n", "missing column"),
        ("distance_m,speed_limit_mps,altitude_m\n0,20,0\n100,x,0\n", "row 2: speed_limit_mps"),
        (
            "distance_m,speed_limit_mps,traffic_factor,altitude_m\n0,20,1.5,0\n1,20,1,0\n",
            "traffic_factor",
        ),
        ("distance_m,speed_limit_mps,altitude_m\n0,20,0\n0,20,0\n", "strictly increasing"),
        ("distance_m,speed_limit_mps,altitude_m\n0,0,0\n10,20,0\n", "speed_mps must be > 0"),
        ("distance_m,speed_limit_mps,altitude_m\n0,20,0\n", "at least 2 points"),
    ],
)
def test_bad_csv_raises_naming_the_problem(text: str, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        parse_route_csv(text)


def _gpx(points: list[tuple[float, float, float, str | None]]) -> str:
    body = []
    for lat, lon, ele, t in points:
        tt = f"<time>{t}</time>" if t else ""
        body.append(f'<trkpt lat="{lat}" lon="{lon}"><ele>{ele}</ele>{tt}</trkpt>')
    return (
        '<?xml version="1.0"?><gpx version="1.1" xmlns="http://www.topografix.com/GPX/1/1">'
        f"<trk><trkseg>{''.join(body)}</trkseg></trk></gpx>"
    )


def test_gpx_distance_time_speed_and_elevation() -> None:
    # Along the equator 0.01° of longitude is 2π·6378137 m/36000 = 1113.195 m (WGS-84 a).
    text = _gpx(
        [
            (0.0, 0.00, 10.0, "2024-01-01T00:00:00Z"),
            (0.0, 0.01, 10.0, "2024-01-01T00:00:50Z"),
            (0.0, 0.02, 60.0, "2024-01-01T00:01:40Z"),
        ]
    )
    r = parse_route_gpx(text)
    step = 2 * math.pi * 6378137.0 / 36000
    assert r.distance_m == pytest.approx(2 * step, rel=1e-9)
    assert [s.speed_mps for s in r.segments] == [22.0, 22.0]  # 1113.2 m / 50 s = 22.26 → 22
    np.testing.assert_allclose([s.slope_rad for s in r.segments], [0.0, math.atan(50 / step)])


def test_gpx_without_times_needs_a_default_speed() -> None:
    text = _gpx([(50.0, 6.0, 40.0, None), (50.01, 6.0, 45.0, None)])
    with pytest.raises(ParameterError, match="default_speed_mps"):
        parse_route_gpx(text)
    r = parse_route_gpx(text, default_speed_mps=20.0)
    assert r.segments[0].speed_mps == 20.0
    assert r.distance_m == pytest.approx(1112.0, rel=2e-3)  # 0.01° of latitude at 50° N


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("<gpx><trk>", "well-formed"),
        (_gpx([(0.0, 0.0, 1.0, None)]), "at least 2"),
        ('<gpx><trkpt lat="0" lon="0"/><trkpt lat="0" lon="1"/></gpx>', "ele"),
        (
            _gpx(
                [(0.0, 0.0, 1.0, "2024-01-01T00:00:10Z"), (0.0, 0.01, 1.0, "2024-01-01T00:00:00Z")]
            ),
            "increasing",
        ),
    ],
)
def test_bad_gpx_raises(text: str, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        parse_route_gpx(text, default_speed_mps=10.0)


def test_route_from_dict_accepts_duration_or_distance_and_slope_frac() -> None:
    r = route_from_dict(
        {
            "name": "d",
            "segments": [
                {"speed_mps": 20.0, "duration_s": 100.0},
                {"speed_mps": 25.0, "distance_m": 5000.0, "slope_frac": 0.05},
                {"speed_mps": 25.0, "distance_m": 200.0, "accel_mps2": -1.0},
            ],
        }
    )
    assert r.segments[1].duration_s == pytest.approx(200.0)
    assert r.segments[1].slope_rad == pytest.approx(math.atan(0.05))
    assert r.segments[2].duration_s == pytest.approx(10.0)  # 200 = 25 t − t²/2 → t = 10 s
    assert route_from_dict(r.to_dict()) == r


@pytest.mark.parametrize(
    ("seg", "match"),
    [
        ({"speed_mps": 20.0}, "exactly one of duration_s and distance_m"),
        ({"speed_mps": 20.0, "duration_s": -1.0}, "duration_s"),
        ({"speed_mps": "fast", "duration_s": 1.0}, "speed_mps"),
        ({"speed_mps": 20.0, "duration_s": 1.0, "slope_rad": 2.0}, "slope_rad"),
        ({"speed_mps": 20.0, "duration_s": 1.0, "wind": 3}, "unknown field"),
        ({"speed_mps": 5.0, "duration_s": 10.0, "accel_mps2": -1.0}, "below zero"),
    ],
)
def test_bad_segment_dict_names_index_and_field(seg: dict[str, object], match: str) -> None:
    with pytest.raises(ParameterError, match=r"segments\[1\].*" + match):
        route_from_dict({"segments": [{"speed_mps": 10.0, "duration_s": 1.0}, seg]})


def test_profile_conserves_energy_and_splits_straddling_steps() -> None:
    segs = (Segment(20.0, 0.0, 7.0), Segment(25.0, math.atan(-0.08), 5.0))
    prof = route_power_profile(MODEL_S, Route(segs), dt_s=4.0)
    p1 = float(traction_power_w(MODEL_S, 20.0))
    p2 = float(traction_power_w(MODEL_S, 25.0, math.atan(-0.08)))
    # steps [0,4) [4,8) [8,12): 4 s of p1; 3 s p1 + 1 s p2; 4 s p2
    np.testing.assert_allclose(prof.power_w, [p1, (3 * p1 + p2) / 4, p2], rtol=1e-12)
    assert prof.energy_j == pytest.approx(7 * p1 + 5 * p2, rel=1e-12)
    assert float(np.sum(prof.power_w) * 4.0) == pytest.approx(prof.energy_j, rel=1e-12)
    assert prof.distance_m[-1] == pytest.approx(7 * 20 + 5 * 25)
    assert prof.distance_at(8.0) == pytest.approx(140 + 25)


def test_profile_ramp_energy_matches_closed_form() -> None:
    # Flat ramp 0 → 20 m/s at a = 1 m/s² (T = 20 s), v = t. Closed form of ∫P dt (eq 2):
    # m(α+γa)·T²/2 + mδ·T⁴/4 + C0·T + C1·T²/2 + C2·T³/3 + C3(r/G)²m²∫(α+γa+δt²)² dt
    m, al, ga, de = 2200.0, 0.098, 0.9911, 0.000166
    k = (0.352 / 9.73) ** 2 * m**2 * 0.000321
    f0 = al + ga
    t = 20.0
    copper = k * (f0**2 * t + 2 * f0 * de * t**3 / 3 + de**2 * t**5 / 5)
    exact = m * f0 * t**2 / 2 + m * de * t**4 / 4 + 2300 * t + 11.927 * t**2 / 2
    exact += 4.4359 * t**3 / 3 + copper
    prof = route_power_profile(MODEL_S, Route((Segment(0.0, 0.0, t, 1.0),)), dt_s=1.0)
    # midpoint rule over 1 s pieces: error O(Δt²·P''), far below 1e-3 of the total here
    assert prof.energy_j == pytest.approx(exact, rel=1e-3)
    assert prof.distance_m[-1] == pytest.approx(200.0, rel=1e-12)


def test_profile_names_the_segment_that_exceeds_the_power_limit() -> None:
    # 40 % grade at 36 m/s: (0.098 + 9.8794·0.3714 + 0.000166·1296)·2200·36 ≈ 315 kW > 270 kW
    segs = (Segment(20.0, 0.0, 5.0), Segment(36.0, math.atan(0.4), 5.0))
    with pytest.raises(InfeasibleError, match="segment 1"):
        route_power_profile(MODEL_S, Route(segs))
    with pytest.raises(ParameterError, match="dt_s"):
        route_power_profile(MODEL_S, Route(segs[:1]), dt_s=0.0)


def test_route_from_dict_points_equals_the_csv_route() -> None:
    points = [
        {"distance_m": 0, "speed_limit_mps": 36.0, "traffic_factor": 0.5, "altitude_m": 10},
        {"distance_m": 1000, "speed_limit_mps": 36.0, "traffic_factor": 0.5, "altitude_m": 20},
        {"distance_m": 2000, "speed_limit_mps": 25.0, "altitude_m": 30},
        {"distance_m": 3000, "speed_limit_mps": 25.0, "traffic_factor": 1.0, "altitude_m": 30},
    ]
    r = route_from_dict({"name": "x", "points": points})
    assert r == parse_route_csv(CSV, name="x")
    with pytest.raises(ParameterError, match="exactly one of segments and points"):
        route_from_dict({"points": points, "segments": []})
    with pytest.raises(ParameterError, match=r"points\[1\]: altitude_m"):
        route_from_dict({"points": [points[0], {"distance_m": 5, "speed_limit_mps": 3}]})


@settings(max_examples=40, deadline=None)
@given(
    steps=st.lists(st.floats(10.0, 5000.0), min_size=1, max_size=30),
    speeds=st.lists(st.sampled_from([8.0, 13.9, 22.2, 27.8, 36.1]), min_size=31, max_size=31),
    grades=st.lists(st.floats(-0.15, 0.15), min_size=31, max_size=31),
    ramps=st.sampled_from([None, 1.0]),
)
def test_discretisation_keeps_length_and_profile_keeps_energy(
    steps: list[float], speeds: list[float], grades: list[float], ramps: float | None
) -> None:
    d = np.concatenate([[0.0], np.cumsum(steps)])
    n = d.size
    alts = np.concatenate([[100.0], 100.0 + np.cumsum(np.asarray(grades[: n - 1]) * steps)])
    r = route_from_points(d, speeds[:n], alts, accel_mps2=ramps)
    assert r.distance_m == pytest.approx(float(d[-1]), rel=1e-9)
    if ramps is None:  # constant-speed segments: time = Σ Δd / v exactly
        assert r.duration_s == pytest.approx(float(np.sum(np.diff(d) / speeds[: n - 1])))
    prof = route_power_profile(MODEL_S, r, dt_s=3.0)
    assert float(np.sum(prof.power_w) * 3.0) == pytest.approx(prof.energy_j, rel=1e-9)
    assert prof.distance_m[-1] == pytest.approx(r.distance_m, rel=1e-9)
