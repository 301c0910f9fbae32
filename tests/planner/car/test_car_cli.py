"""``socplan range`` and ``socplan routes``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from api.cli import main
from planner.car import estimate_drive, load_benchmark_route


def test_range_json_matches_the_planner(capsys: pytest.CaptureFixture[str]) -> None:
    assert (
        main(["range", "benchmark_3", "--soc", "0.8", "--budget", "0.1,0.3", "--dt", "2", "--json"])
        == 0
    )
    doc = json.loads(capsys.readouterr().out)
    ref = estimate_drive(load_benchmark_route(3), 0.8, budgets=(0.1, 0.3), dt_s=2.0)
    assert doc["soc_end"] == pytest.approx(ref.aware.soc_end)
    assert doc["classic"]["soc_end"] == pytest.approx(ref.classic.soc_end)
    assert doc["driving_time_s"] == pytest.approx(9747.0, abs=1.0)  # Table VII, by construction
    assert [r["limited_by"] for r in doc["ranges"]] == ["budget", "budget"]
    assert set(doc["classic"]) >= {"soc_end", "distance_reached_m", "driving_time_s", "ranges"}


def test_range_text_and_run_out(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["range", "benchmark_1", "--soc", "0.5", "--budget", "0.2", "--dt", "5"]) == 0
    out = capsys.readouterr().out
    assert "runs out" in out and "range for 20 % SOC" in out


def test_range_reads_csv_and_gpx_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    csv_path = tmp_path / "r.csv"
    csv_path.write_text(
        "distance_m,speed_limit_mps,traffic_factor,altitude_m\n"
        "0,25,1,0\n5000,25,1,50\n10000,25,1,0\n"
    )
    assert main(["range", str(csv_path), "--json", "--dt", "5"]) == 0
    assert json.loads(capsys.readouterr().out)["route"]["distance_m"] == pytest.approx(10000.0)
    gpx = tmp_path / "r.gpx"
    gpx.write_text(
        '<gpx><trk><trkseg><trkpt lat="50.0" lon="6.0"><ele>40</ele></trkpt>'
        '<trkpt lat="50.05" lon="6.0"><ele>90</ele></trkpt></trkseg></trk></gpx>'
    )
    assert main(["range", str(gpx), "--json"]) == 2  # no <time>, no --speed-mps
    assert "default_speed_mps" in capsys.readouterr().err
    assert main(["range", str(gpx), "--speed-mps", "20", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["route"]["distance_m"] == pytest.approx(5560.0, rel=2e-3)  # 0.05° of latitude


def test_routes_comparison_marks_dominated(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["routes", "benchmark_1", "benchmark_2", "benchmark_3", "--dt", "5", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    rows = {r["name"]: r for r in doc["routes"]}
    assert rows["benchmark_2"]["dominated"] is True
    assert rows["benchmark_1"]["dominated"] is False
    assert main(["routes", "benchmark_1", "benchmark_2", "--dt", "5"]) == 0
    assert "dominated by benchmark_1" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["range", "benchmark_1", "--budget", "0.1,x"], "--budget"),
        (["range", "benchmark_1", "--budget", "1.5"], "budgets[0]"),
        (["range", "missing.csv"], "no such route file"),
        (["range", "benchmark_1", "--dt", "0"], "dt_s"),
        (["routes", "benchmark_1", "benchmark_1"], "unique"),
    ],
)
def test_bad_input_exits_2_with_one_line(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_unknown_suffix(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = tmp_path / "r.txt"
    p.write_text("x")
    assert main(["range", str(p)]) == 2
    assert "unknown route format" in capsys.readouterr().err
