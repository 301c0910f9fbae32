"""Service settings: environment variables, an optional settings file, then defaults.

Every field can be set as ``SOCPLAN_<FIELD>`` in the environment (``SOCPLAN_DATA_DIR``,
``SOCPLAN_TOKEN``, ``SOCPLAN_DATABASE_URL``, ``SOCPLAN_HOST``, ``SOCPLAN_PORT``, ...) or in a
TOML or JSON file named by ``SOCPLAN_SETTINGS_FILE``. Precedence, highest first: values passed to
:class:`Settings` in code (the CLI does this for its flags), the environment, the settings file,
the defaults below.
"""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, SecretStr, field_validator, model_validator
from pydantic_settings import (
    BaseSettings,
    JsonConfigSettingsSource,
    PydanticBaseSettingsSource,
    SettingsConfigDict,
    TomlConfigSettingsSource,
)

#: Name of the environment variable that points at an optional TOML or JSON settings file.
SETTINGS_FILE_ENV = "SOCPLAN_SETTINGS_FILE"

#: Shortest bearer token accepted [characters]: 16 URL-safe characters are ~96 bits.
MIN_TOKEN_CHARS = 16

#: Name of the SQLite file inside the data directory when no database URL is set.
SQLITE_FILE_NAME = "socplan.db"


def default_data_dir() -> Path:
    """``$XDG_DATA_HOME/socplan`` or ``~/.local/share/socplan``."""
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "socplan"


def _duration_s(
    default: float, description: str, *, most_s: float | None, zero_turns_off: bool = False
) -> Any:
    """A duration setting [s]: above 0 (or 0 too, where 0 turns the feature off), at most
    ``most_s`` (``None``: no upper bound). pydantic's error names the setting and the bound."""
    low = {"ge": 0} if zero_turns_off else {"gt": 0}
    return Field(default=default, le=most_s, description=description, **low)


def _count(default: int, description: str, *, least: int, most: int | None) -> Any:
    """A whole-number setting from ``least`` to ``most`` (``None``: no upper bound)."""
    return Field(default=default, ge=least, le=most, description=description)


class Settings(BaseSettings):
    """Configuration of the socplan service (see the module docstring for the sources)."""

    model_config = SettingsConfigDict(env_prefix="SOCPLAN_", extra="ignore", frozen=True)

    data_dir: Path = Field(
        default_factory=default_data_dir,
        description="Directory holding the SQLite database and the cached ΔSOC table.",
    )
    token: SecretStr | None = Field(
        default=None,
        description="Bearer token for the commanding endpoints; generated at start when unset.",
    )
    database_url: str | None = Field(
        default=None,
        description="Any SQLAlchemy URL; default: SQLite file socplan.db in data_dir (WAL).",
    )
    sqlite_synchronous: Literal["NORMAL", "FULL"] = Field(
        default="NORMAL",
        description=(
            "SQLite PRAGMA synchronous in WAL mode. NORMAL survives a killed process (every "
            "committed write is in the WAL); FULL also survives a power loss, at one fsync per "
            "commit."
        ),
    )
    host: str = Field(default="127.0.0.1", description="Address to bind; loopback by default.")
    port: int = Field(default=8000, ge=0, le=65535, description="TCP port (0: any free port).")
    table_path: Path | None = Field(
        default=None,
        description="ΔSOC table file; default: the planner's cache path for the model below.",
    )
    airframe: str = Field(
        default="ardrone2",
        description="planner.drone airframe: a preset name (ardrone2, paper, sitl-quad, m300) or "
        "an airframe file (.toml or .json, docs/drone.md).",
    )
    pack: str = Field(
        default="ecker3s1p",
        description="planner.battery pack preset name (ecker3s1p: the fitted 3S 5 Ah pack).",
    )
    table_axes: dict[str, Any] | None = Field(
        default=None,
        description="Table grid (planner.table.TableAxes.from_dict); default Algorithm 1's.",
    )
    build_table_if_missing: bool = Field(
        default=True,
        description="Build (Algorithm 1) and cache the table when the file is missing.",
    )
    vehicle_connect_timeout_s: float = _duration_s(
        10.0, "Wait for a vehicle's first heartbeat [s].", most_s=600
    )
    log_level: str = Field(default="info", description="Log level of the service loggers.")
    max_body_bytes: int = _count(
        1_000_000,
        "Largest request body [bytes]; a longer one is answered 413 unread.",
        least=1024,
        most=1_000_000_000,
    )
    allowed_hosts: list[str] = Field(
        default_factory=list,
        description="Host header names served besides loopback (127.0.0.1, localhost, ::1) "
        "and the bound address; '*' serves any (turns the DNS-rebinding guard off).",
    )
    rate_limit_per_s: float = Field(
        default=20.0,
        ge=0,
        le=100_000,
        description="Requests per second per client address (token bucket; 0: no limit).",
    )
    rate_limit_burst: int = _count(40, "Requests a client may send at once.", least=1, most=100_000)
    rate_limit_loopback: bool = Field(
        default=False,
        description="Rate-limit loopback clients too (by default only remote ones are).",
    )
    plans_need_token: bool = Field(
        default=False, description="POST /v1/plans needs the bearer token as well."
    )
    direct_dispatch: bool = Field(
        default=True,
        description="POST /v1/plans is answered ahead of FastAPI's router (api.direct_dispatch; "
        "the same answers, less CPU); off: through the router.",
    )
    max_sse_clients: int = _count(
        16, "Concurrent vehicle streams (SSE); more: 503.", least=1, most=10_000
    )
    http_header_timeout_s: float = _duration_s(
        10.0, "A connection must send its first request's headers within this [s].", most_s=600
    )
    http_keep_alive_s: float = _duration_s(
        5.0, "Idle keep-alive connections close after [s].", most_s=600
    )
    max_connections: int = _count(
        1000, "Open HTTP connections; more get 503.", least=1, most=100_000
    )
    work_pool_size: int = Field(
        default_factory=lambda: min(2, os.cpu_count() or 1),
        ge=0,
        le=64,
        description="Worker processes for CPU-heavy requests (range, exact orders, larger plans, "
        "fleet plans); default min(2, CPUs); 0 computes them in the service's thread pool.",
    )
    work_queue_max: int = _count(
        64,  # a burst of 20 exact plans (a dispatcher re-planning 20 vehicles) must not be refused
        "Heavy requests that may wait for a free worker; one more gets 503.",
        least=0,
        most=10_000,
    )
    work_deadline_s: float = _duration_s(
        30.0,
        "Longest a heavy computation may run in its worker [s] (and wait for one); past it: "
        "503 with Retry-After, and the worker is killed and replaced.",
        most_s=3600,
    )
    work_pool_prestart: bool = Field(
        default=True,
        description="Start the workers' forkserver with the service (it imports the planner "
        "once, 1–3 s of CPU), so the first heavy request does not wait for it.",
    )
    preload_kernels: bool = Field(
        default=True,
        description="Load the planner's compiled kernels (numba) at start-up, before the first "
        "request: 1–4 s from their disk cache, about 20 s when they are first compiled. Off, "
        "the first plan of a new task pays it on the event loop and every request waits.",
    )
    plans_max_kept: int = _count(
        10_000,
        "Stored plans kept; beyond it the oldest that no execution refers to are removed (0: "
        "no limit). Full of executed plans: 507.",
        least=0,
        most=100_000_000,
    )
    plans_max_age_s: float = _duration_s(
        90 * 86400.0,
        "Plans older than this [s] that no execution refers to are removed (default 90 days; "
        "0: kept for ever).",
        most_s=None,
        zero_turns_off=True,
    )
    plans_max_bytes_per_client: int = _count(
        200_000_000,
        "Bytes of stored plans (request + document JSON) per client (the token holder, or an "
        "address); beyond it the client's oldest go first; no room: 429 (0: no limit).",
        least=0,
        most=None,
    )
    store_check_interval_s: float = _duration_s(
        30.0,
        "Seconds between the store's integrity checks (SQLite quick_check and 'is the file "
        "still the one opened'); 0 turns the periodic check off.",
        most_s=86400,
        zero_turns_off=True,
    )
    instance_id: str | None = Field(
        default=None,
        min_length=1,
        max_length=100,
        description="This service instance's name in vehicle leases (docs/scaling.md); "
        "default: host name, process id and 4 random hex digits.",
    )
    lease_ttl_s: float = Field(
        default=10.0,
        ge=0.5,
        le=3600,
        description="A vehicle lease lasts this long after its last renewal [s]; another "
        "instance takes the vehicle over once it has expired.",
    )
    lease_renew_s: float = _duration_s(
        2.0,
        "The holder renews its leases (and takes free ones) this often [s]; must be below a "
        "third of lease_ttl_s.",
        most_s=600,
    )
    closeout_timeout_s: float = _duration_s(
        3600.0,
        "How long an instance that took over an interrupted execution watches the vehicle for "
        "landing and disarm before closing it out as unknown [s].",
        most_s=86400,
    )

    @model_validator(mode="after")
    def _renew_well_inside_ttl(self) -> Settings:
        if self.lease_renew_s * 3 > self.lease_ttl_s:
            raise ValueError(
                f"lease_renew_s ({self.lease_renew_s} s) must be at most a third of "
                f"lease_ttl_s ({self.lease_ttl_s} s): a late renewal would lose the lease"
            )
        return self

    @field_validator("token", mode="after")
    @classmethod
    def _token_long_enough(cls, value: SecretStr | None) -> SecretStr | None:
        if value is not None and len(value.get_secret_value()) < MIN_TOKEN_CHARS:
            secret = value.get_secret_value()
            what = "is empty" if not secret.strip() else f"has {len(secret)} characters"
            raise ValueError(
                f"the token {what}; use at least {MIN_TOKEN_CHARS} random characters "
                "(or leave SOCPLAN_TOKEN unset to get a generated one)"
            )
        return value

    @field_validator("data_dir", "table_path", mode="after")
    @classmethod
    def _expand(cls, value: Path | None) -> Path | None:
        return None if value is None else value.expanduser()

    @classmethod
    def settings_customise_sources(
        cls,
        settings_cls: type[BaseSettings],
        init_settings: PydanticBaseSettingsSource,
        env_settings: PydanticBaseSettingsSource,
        dotenv_settings: PydanticBaseSettingsSource,
        file_secret_settings: PydanticBaseSettingsSource,
    ) -> tuple[PydanticBaseSettingsSource, ...]:
        sources: list[PydanticBaseSettingsSource] = [init_settings, env_settings]
        path = os.environ.get(SETTINGS_FILE_ENV)
        if path:
            file = Path(path).expanduser()
            if not file.is_file():
                raise ValueError(f"{SETTINGS_FILE_ENV}={path}: no such file")
            if file.suffix.lower() == ".json":
                sources.append(JsonConfigSettingsSource(settings_cls, json_file=file))
            elif file.suffix.lower() == ".toml":
                sources.append(TomlConfigSettingsSource(settings_cls, toml_file=file))
            else:
                raise ValueError(f"{SETTINGS_FILE_ENV}={path}: expected a .toml or .json file")
        return tuple(sources)

    @property
    def resolved_database_url(self) -> str:
        """The SQLAlchemy URL in use: ``database_url`` or the SQLite file in ``data_dir``."""
        if self.database_url:
            return self.database_url
        return f"sqlite:///{(self.data_dir / SQLITE_FILE_NAME).resolve()}"

    def with_updates(self, **changes: Any) -> Settings:
        """A copy with some fields replaced (validated again)."""
        data = self.model_dump()
        if self.token is not None:
            data["token"] = self.token.get_secret_value()
        data.update(changes)
        return Settings(**data)


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The settings of this process, read once."""
    return Settings()
