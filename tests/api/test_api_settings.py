"""api.settings: environment, settings file and explicit values, in that order of precedence."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from api.settings import Settings


def _clear(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in ("DATA_DIR", "TOKEN", "DATABASE_URL", "HOST", "PORT", "SETTINGS_FILE"):
        monkeypatch.delenv(f"SOCPLAN_{name}", raising=False)


def test_defaults_bind_loopback_and_use_sqlite_in_the_data_dir(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    _clear(monkeypatch)
    s = Settings(data_dir=tmp_path)
    assert s.host == "127.0.0.1"
    assert s.port == 8000
    assert s.token is None
    assert s.resolved_database_url == f"sqlite:///{(tmp_path / 'socplan.db').resolve()}"


def test_environment_overrides_file_and_init_overrides_environment(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    _clear(monkeypatch)
    file = tmp_path / "socplan.toml"
    file.write_text('port = 9001\nhost = "127.0.0.2"\ndatabase_url = "sqlite:///x.db"\n')
    monkeypatch.setenv("SOCPLAN_SETTINGS_FILE", str(file))
    monkeypatch.setenv("SOCPLAN_PORT", "9002")
    monkeypatch.setenv("SOCPLAN_TOKEN", "s3cret-0123456789abc")
    s = Settings()
    assert s.port == 9002  # environment beats the file
    assert s.host == "127.0.0.2"  # from the file
    assert s.resolved_database_url == "sqlite:///x.db"
    assert s.token is not None and s.token.get_secret_value() == "s3cret-0123456789abc"
    assert "s3cret-0123456789abc" not in repr(s)  # a secret is not printed
    assert Settings(port=9003).port == 9003  # explicit (CLI flag) beats the environment
    assert s.with_updates(port=1).token == s.token


def test_json_settings_file(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    _clear(monkeypatch)
    file = tmp_path / "socplan.json"
    file.write_text(json.dumps({"data_dir": str(tmp_path / "d"), "pack": "lipo3s5000"}))
    monkeypatch.setenv("SOCPLAN_SETTINGS_FILE", str(file))
    assert Settings().data_dir == tmp_path / "d"


def test_bad_settings_name_the_problem(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    _clear(monkeypatch)
    monkeypatch.setenv("SOCPLAN_SETTINGS_FILE", str(tmp_path / "missing.toml"))
    with pytest.raises(ValueError, match="no such file"):
        Settings()
    monkeypatch.delenv("SOCPLAN_SETTINGS_FILE")
    with pytest.raises(ValueError, match="port"):
        Settings(port=70000)


@pytest.mark.parametrize(
    ("field", "value", "reason"),
    [
        ("work_deadline_s", 0, "greater than 0"),  # a duration: above 0
        ("http_keep_alive_s", 601, "less than or equal to 600"),
        ("plans_max_age_s", -1, "greater than or equal to 0"),  # 0 turns retention by age off
        ("store_check_interval_s", 86401, "less than or equal to 86400"),
        ("max_sse_clients", 0, "greater than or equal to 1"),  # a count from 1
        ("work_queue_max", 10_001, "less than or equal to 10000"),
        ("plans_max_bytes_per_client", -1, "greater than or equal to 0"),
    ],
)
def test_a_bound_setting_out_of_range_names_the_setting_and_its_bound(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, field: str, value: float, reason: str
) -> None:
    _clear(monkeypatch)
    with pytest.raises(ValueError, match=rf"(?s){field}\n.*{reason}"):
        Settings(data_dir=tmp_path, **{field: value})
    # the bound itself is accepted (the constraint is the documented one, not off by one)
    if "equal" in reason:
        bound = float(reason.rsplit(" ", 1)[1])
        assert getattr(Settings(data_dir=tmp_path, **{field: bound}), field) == bound
