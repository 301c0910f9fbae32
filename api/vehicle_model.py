"""Each vehicle's own model: its airframe and pack, their ΔSOC table, and its safety inputs.

A vehicle flies the airframe and pack kept in its options (``PUT /v1/vehicles/{id}/airframe``,
``POST .../calibrate``), else the service's (``SOCPLAN_AIRFRAME``, ``SOCPLAN_PACK``).
:class:`VehicleTables` gives the ΔSOC table of that airframe and pack: the service's own table
when the configuration is the service's, otherwise one built on demand
(:func:`planner.table.envelope.default_model`: a grid from the airframe's envelope), kept in
memory and in the configuration-hashed file of the data directory, one per configuration.

:func:`vehicle_safety` is the REST side of the decision: the vehicle's stored safety document
(learned consumption multiplier, latched battery anomaly) turned into
:class:`planner.safety.SafetyInputs` by :func:`planner.safety.inputs_from_state` — the call
the executor makes before each re-plan — with the start SOC the request gives (σ 0) or the
vehicle's live estimate and its σ.
"""

from __future__ import annotations

import functools
import json
import logging
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

logger = logging.getLogger(__name__)
logger.addHandler(logging.NullHandler())

__all__ = [
    "KEPT_ON_REREGISTER",
    "DecisionContext",
    "VehicleModelsMixin",
    "VehicleTables",
    "decision_context",
    "model_summary",
    "needs_build",
    "no_vehicle_safety",
    "table_at",
    "vehicle_airframe",
    "vehicle_safety",
]


#: Vehicle options a re-registration (``POST /v1/vehicles`` with the same id) keeps: the
#: vehicle's own airframe (with its calibration and validity envelope) and pack.
KEPT_ON_REREGISTER = ("airframe", "pack")


def vehicle_airframe(record: Any, settings: Any) -> tuple[Any, Any, str]:
    """(Airframe, PackParams, pack spec) a vehicle flies: its own (options ``airframe`` and
    ``pack``) or the service's."""
    from planner.battery import get_pack
    from planner.drone import airframe_from_file_dict, get_airframe

    doc = record.options.get("airframe") if record is not None else None
    airframe = (
        airframe_from_file_dict(doc, "airframe")
        if isinstance(doc, dict)
        else get_airframe(settings.airframe)
    )
    pack_spec = (record.options.get("pack") if record is not None else None) or settings.pack
    return airframe, get_pack(pack_spec), pack_spec


def model_summary(table: Any, pack_spec: str | None = None) -> dict[str, Any]:
    """What a plan or an execution was computed with: airframe and pack names, the table's
    configuration and content hashes."""
    from planner.table import table_config_hash

    model = table.model
    return {
        "airframe": model.airframe.name,
        "pack": pack_spec if pack_spec is not None else model.pack.name,
        "table_config_hash": table_config_hash(model, table.axes),
        "table_hash": table.content_hash,
    }


class VehicleTables:
    """One ΔSOC table per (airframe, pack) configuration, built on demand and cached.

    Parameters
    ----------
    settings : api.settings.Settings
        ``data_dir`` (where built tables are cached) and ``table_axes`` (a grid override).
    default_table : planner.table.DeltaSocTable
        The service's table: used for vehicles without their own airframe and pack, and for
        any whose configuration is the same.
    """

    def __init__(self, settings: Any, default_table: Any) -> None:
        self.settings = settings
        self.default_table = default_table
        self._lock = threading.Lock()
        self._tables: dict[str, Any] = {}
        self._keys: dict[str, str | None] = {}  # options fingerprint -> configuration hash
        self._paths: dict[str, str] = {}  # configuration hash -> cached table file

    def _model_and_axes(self, airframe: Any, pack: Any) -> tuple[Any, Any]:
        from planner.table import TableAxes
        from planner.table.envelope import default_model

        grid = self.settings.table_axes
        axes = None if grid is None else TableAxes.from_dict(grid)
        return default_model(airframe, pack, axes)

    def key(self, record: Any) -> str | None:
        """The configuration hash of a vehicle's table; None for the service's table."""
        from planner.table import table_config_hash

        if record is None or not ({"airframe", "pack"} & set(record.options)):
            return None
        fp = json.dumps(
            [record.options.get("airframe"), record.options.get("pack")], sort_keys=True
        )
        if fp in self._keys:
            return self._keys[fp]
        airframe, pack, _ = vehicle_airframe(record, self.settings)
        model, axes = self._model_and_axes(airframe, pack)
        key: str | None = table_config_hash(model, axes)
        default = self.default_table
        if key == table_config_hash(default.model, default.axes):
            key = None
        self._keys[fp] = key
        return key

    def cached(self, record: Any) -> Any | None:
        """The vehicle's table if it is at hand (no build), else None."""
        key = self.key(record)
        if key is None:
            return self.default_table
        with self._lock:
            return self._tables.get(key)

    def for_vehicle(self, record: Any) -> Any:
        """The vehicle's table, built (seconds) and cached when it is not yet."""
        key = self.key(record)
        if key is None:
            return self.default_table
        with self._lock:  # one build per configuration, even with concurrent requests
            table = self._tables.get(key)
            if table is None:
                from planner.table import default_table_path, load_or_build

                airframe, pack, pack_spec = vehicle_airframe(record, self.settings)
                model, axes = self._model_and_axes(airframe, pack)
                path = Path(default_table_path(self.settings.data_dir, model, axes))
                path.parent.mkdir(parents=True, exist_ok=True)
                logger.info(
                    "table for vehicle %s (%s, %s): %s",
                    record.vehicle_id,
                    airframe.name,
                    pack_spec,
                    path.name,
                )
                table = load_or_build(model, axes, path)
                self._tables[key] = table
                self._paths[key] = str(path)
            return table

    def path(self, record: Any) -> str | None:
        """The cached file of a vehicle's own table (None: the service's table, or not built
        yet); a worker process loads it with :func:`table_at`."""
        key = self.key(record)
        return None if key is None else self._paths.get(key)


_AT: dict[str, Any] = {}
_AT_LOCK = threading.Lock()


def table_at(path: str) -> Any:
    """The table in ``path`` (a vehicle's cached table), loaded once per process."""
    from planner.table import load_table

    with _AT_LOCK:
        table = _AT.get(path)
        if table is None:
            table = _AT[path] = load_table(path)
        return table


@functools.cache
def no_vehicle_safety() -> Any:
    """The decision's inputs without a vehicle: an operator-given SOC (σ 0), the prior
    model error, nothing latched. The same frozen object every time (a pure function of no
    input; making it cost about 60 µs, a request's without a vehicle)."""
    from planner.safety import inputs_from_state

    return inputs_from_state(None, 0.0)


def vehicle_safety(
    store: Any, vehicle_id: str, soc_estimate: dict[str, Any] | None, soc_given: float | None
) -> tuple[Any, float | None, dict[str, Any]]:
    """(SafetyInputs, start SOC, where the SOC came from) for a REST decision on a vehicle.

    ``soc_given`` (the request's SOC, σ 0) wins; otherwise the vehicle's live estimate
    ``soc_estimate`` (``{"soc", "soc_std", "source", "time_s"}``, see
    :meth:`api.deps.Fleet.soc_estimate`) with its σ; None when there is neither (the caller
    answers 422). The start SOC is clamped into [0, 1] as the executor does.
    """
    from planner.safety import estimate_sigma, inputs_from_state

    state = store.get_vehicle_safety(vehicle_id)
    if soc_given is not None:
        return (
            inputs_from_state(state, 0.0),
            float(soc_given),
            {"source": "request", "soc_std": 0.0},
        )
    if soc_estimate is None or soc_estimate.get("soc") is None:
        return inputs_from_state(state, 0.0), None, {"source": None}
    sigma = estimate_sigma(soc_estimate.get("soc_std"))
    soc = min(max(float(soc_estimate["soc"]), 0.0), 1.0)
    source = {
        "source": soc_estimate.get("source"),
        "soc_std": sigma,
        "soc_estimated": float(soc_estimate["soc"]),
        "time_s": soc_estimate.get("time_s"),
    }
    return inputs_from_state(state, sigma), soc, source


@dataclass(frozen=True, slots=True)
class DecisionContext:
    """Everything a REST decision takes besides the request's tasks: picklable, so the plan
    computation stays a plain function of its inputs.

    Attributes
    ----------
    table : the ΔSOC table (the vehicle's own, or the service's)
    safety : planner.safety.SafetyInputs
    soc : float or None
        The start SOC (the request's, else the vehicle's estimate clamped into [0, 1]). [1]
    soc_source : dict
        Where ``soc`` came from (``source``, ``soc_std``, ...).
    vehicle_id : str or None
    planned_with : dict
        :func:`model_summary` of ``table``.
    table_path : str or None
        The cached file of a vehicle's own table (what a worker process loads); None for the
        service's table.
    """

    table: Any
    safety: Any
    soc: float | None
    soc_source: dict[str, Any]
    vehicle_id: str | None
    planned_with: dict[str, Any]
    table_path: str | None = None

    def annotations(self) -> dict[str, Any]:
        """What a plan document is given beside the planner's own keys: ``vehicle_id``,
        ``soc_source`` and ``planned_with``."""
        return {
            "vehicle_id": self.vehicle_id,
            "soc_source": self.soc_source,
            "planned_with": self.planned_with,
        }


_SUMMARIES: dict[int, dict[str, Any]] = {}


def _summary(table: Any, pack_spec: str | None) -> dict[str, Any]:
    key = id(table)
    got = _SUMMARIES.get(key)
    if got is None or got["table_hash"] != table.content_hash:
        got = model_summary(table)
        _SUMMARIES[key] = got
    return {**got, "pack": pack_spec} if pack_spec else dict(got)


def needs_build(fleet: Any, vehicle_id: str | None) -> bool:
    """True when the vehicle's table is not at hand yet (the caller builds it off the event
    loop)."""
    if vehicle_id is None or fleet.tables is None:
        return False
    return fleet.table_for(vehicle_id, build=False) is None


def decision_context(
    fleet: Any, table: Any, vehicle_id: str | None, soc_given: float | None
) -> DecisionContext:
    """The :class:`DecisionContext` of a REST decision.

    Without a vehicle: the service's table, an operator-given SOC (σ 0), the prior model
    error, nothing latched. With ``vehicle_id``: its own table, its stored safety state, the
    request's SOC (σ 0) or its live estimate and σ.

    Raises
    ------
    NotFoundError
        No vehicle with this id.
    """
    from api.errors import NotFoundError

    if vehicle_id is None:
        return DecisionContext(
            table, no_vehicle_safety(), soc_given, {"source": "request", "soc_std": 0.0},
            None, _summary(table, None),
        )  # fmt: skip
    record = fleet.store.get_vehicle(vehicle_id)
    if record is None:
        raise NotFoundError("vehicle", vehicle_id)
    vtable = fleet.table_for(vehicle_id)
    estimate = None if soc_given is not None else fleet.soc_estimate(vehicle_id)
    safety, soc, source = vehicle_safety(fleet.store, vehicle_id, estimate, soc_given)
    return DecisionContext(
        vtable,
        safety,
        soc,
        source,
        vehicle_id,
        _summary(vtable, record.options.get("pack")),
        None if fleet.tables is None else fleet.tables.path(record),
    )


class VehicleModelsMixin:
    """Each vehicle's table, pack and live SOC estimate, mixed into :class:`api.live.Fleet`."""

    store: Any
    table: Any
    settings: Any
    tables: VehicleTables | None
    link: Any
    executing: Any
    _soc_estimate: Any

    def table_for(self, vehicle_id: str, *, build: bool = True) -> Any:
        """The ΔSOC table a vehicle plans and executes with: its own airframe and pack's
        (built on demand when ``build``; else None while it is not built yet), or the
        service's."""
        if self.tables is None:
            return self.table
        record = self.store.get_vehicle(vehicle_id)
        return self.tables.for_vehicle(record) if build else self.tables.cached(record)

    def pack_of(self, vehicle_id: str) -> Any:
        """The pack a vehicle flies (its own, else the service's table's)."""
        if self.tables is not None and self.settings is not None:
            record = self.store.get_vehicle(vehicle_id)
            if record is not None:
                try:
                    return vehicle_airframe(record, self.settings)[1]
                except (ValueError, KeyError, FileNotFoundError):
                    logger.exception("vehicle %s: its pack cannot be read", vehicle_id)
                    return None
        return getattr(getattr(self.table, "model", None), "pack", None)

    def soc_estimate(self, vehicle_id: str) -> dict[str, Any] | None:
        """The vehicle's live SOC estimate (``soc``, ``soc_std``, ``time_s``, ``source``), as
        ``GET /v1/vehicles/{id}`` shows it, or None."""
        link = self.link(vehicle_id)
        snapshot: dict[str, Any] = {} if link is None else link.snapshot().to_dict()
        estimate: dict[str, Any] | None = self._soc_estimate(
            vehicle_id, snapshot, self.executing(vehicle_id)
        )
        return estimate
