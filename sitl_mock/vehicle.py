"""The simulated vehicle: one thread runs the clock, the protocol, the flight and the battery.

Simulated time advances in fixed steps of ``SimConfig.dt_s``, ``speedup`` times faster than the
wall clock; every MAVLink timestamp and stream rate is in simulated time. Between steps the
thread waits on the socket, so messages are answered within a fraction of a step.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Iterator

from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.ardupilot import ArduPilot
from sitl_mock.commands import CommandHandling
from sitl_mock.config import FaultConfig, SimConfig
from sitl_mock.control import FlightControl
from sitl_mock.flight import Body, Primitive, Wait
from sitl_mock.inject import FaultInjection
from sitl_mock.link import Endpoint, LinkFaults
from sitl_mock.mission import MissionItem
from sitl_mock.mission_protocol import MissionProtocol
from sitl_mock.params import ParamStore
from sitl_mock.personality import Personality
from sitl_mock.physics import Physics
from sitl_mock.px4 import PX4
from sitl_mock.storage import MissionStoreAndBattery
from sitl_mock.streams import DEFAULT_RATES_S
from sitl_mock.telemetry import Telemetry
from sitl_mock.transport import open_transport
from sitl_mock.truth import TruthLog, TruthSample
from sitl_mock.vehicle_state import ON_GROUND

log = logging.getLogger(__name__)

#: ``SimConfig.autopilot`` -> its personality (every autopilot-specific behaviour).
PERSONALITIES: dict[str, type[Personality]] = {"ardupilot": ArduPilot, "px4": PX4}


class SimVehicle(FlightControl, MissionStoreAndBattery, CommandHandling, Telemetry, FaultInjection):
    """A simulated multicopter on a MAVLink link (see ``docs/sitl_mock.md``).

    Parameters
    ----------
    config
        :class:`~sitl_mock.config.SimConfig`.
    """

    def __init__(self, config: SimConfig) -> None:
        self.config = config
        self.autopilot = config.autopilot
        self.pers: Personality = PERSONALITIES[config.autopilot]()
        self.truth = TruthLog(config.truth_max_samples)
        self.physics = Physics(
            config.airframe,
            config.pack,
            config.capacity_fade_frac,
            config.resistance_growth_frac,
            config.start_soc,
            config.power_factor,
        )
        self.params = ParamStore(config.autopilot)
        nominal_mah = self.physics.nominal_pack.capacity_ah * 1000.0
        cap_mah = (
            config.battery_capacity_mah if config.battery_capacity_mah is not None else nominal_mah
        )
        self.pers.configure(self, cap_mah)
        self.params.set(self.pers.sysid_param, config.system_id)
        self.params.set("SIM_SPEEDUP", config.speedup)
        self.params.set("SIM_PLD_KG", config.payload_kg)
        for name, value in config.params.items():
            if name not in self.params:
                raise ValueError(
                    f"params: unknown {config.autopilot} parameter {name!r}; "
                    f"known: {self.params.names()}"
                )
            self.params.set(name, value)
        self._faults_cfg: FaultConfig = config.faults
        self._link_faults = LinkFaults.from_config(config.faults)
        self._pending_battery_steps = sorted(config.faults.battery_steps, key=lambda s: s.at_s)
        self._pending_foreign = sorted(config.faults.second_uploader_at_s)
        self._lock = threading.RLock()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._started = threading.Event()
        self._error: BaseException | None = None
        self.endpoint: Endpoint | None = None
        lat, lon, alt = config.home_deg
        self.home = (float(lat), float(lon), float(alt))
        self.body = Body(lat_deg=self.home[0], lon_deg=self.home[1])
        self.sim_time_s = 0.0
        self._steps = 0
        # vehicle state
        self.armed = False
        self.auto_armed = False
        self.landed_state = ON_GROUND
        self.dead = False  # battery cut-off: motors can no longer be driven
        self.crashed = False
        self.payload_kg = float(config.payload_kg)
        self._load_queue = list(config.load_queue_kg)
        self.custom_mode = self.pers.boot_mode
        self.mission: list[MissionItem] = []
        #: every mission the vehicle has ever accepted (for tests: never a corrupt one)
        self.accepted_missions: list[list[MissionItem]] = []
        self.mission_seq = 0
        self.mission_state = mavlink.MISSION_STATE_NO_MISSION
        self._mission_ran = False
        self._speed_override_h: float | None = None
        self._speed_override_up: float | None = None
        self._speed_override_dn: float | None = None
        self._ctrl: Iterator[Primitive] = self._ground_gen()
        self._prim: Primitive | None = None
        self._jump_counts: dict[int, int] = {}
        # battery monitor (charge counting)
        self.consumed_mah = 0.0
        self.consumed_wh = 0.0
        start_frac = (
            config.counter_start_frac if config.counter_start_frac is not None else config.start_soc
        )
        self._counter_start_frac = float(start_frac)
        self._avg_current_a = 15.0  # PX4 BAT_AVRG_CURRENT seed
        self._low_volt_since: float | None = None
        self._fs_level = 0  # 0 none, 1 low, 2 critical, 3 emergency
        # energy of the running step
        self._step_energy_j = 0.0
        self._step_infeasible = False
        self._infeasible_reported = False
        self._landed_since: float | None = None
        # telemetry schedule
        self._intervals = self.pers.boot_intervals(DEFAULT_RATES_S[config.autopilot])
        self._utc0_s = time.time()  # the vehicle's UTC at boot; its clock runs in sim time
        self._next_due: dict[int, float] = dict.fromkeys(self._intervals, 0.0)
        self._protocol: MissionProtocol | None = None
        self._mission_ctrl: Iterator[Primitive] | None = None
        self._param_stream: list[str] = []
        self._statustexts: list[tuple[int, str]] = []
        self.gcs_seen: set[tuple[int, int]] = set()
        self._cmd_frame = 0

    # ================================================================== public API
    def start(self) -> SimVehicle:
        """Open the socket and start the simulation thread; returns once listening."""
        if self._thread is not None:
            return self
        transport = open_transport(self.config.connect)
        self.endpoint = Endpoint(
            transport, self.config.system_id, self._link_faults, seed=self._faults_cfg.seed
        )
        self._protocol = self.pers.mission_protocol(
            self.endpoint.codec,
            self._mission_for_download,
            self._commit_mission,
            self._can_clear,
            self._clear_mission,
            self._event,
            self._send_statustext,
        )
        self._event(
            "boot",
            f"{self.autopilot} sysid {self.config.system_id} on "
            f"{self.config.connect} -> {transport.client_url}",
        )
        self._thread = threading.Thread(
            target=self._run, name=f"sitl_mock-{self.autopilot}", daemon=True
        )
        self._thread.start()
        self._started.wait(5.0)
        return self

    def stop(self) -> None:
        """Stop the thread and close the socket (idempotent)."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)
        if self.endpoint is not None:
            self.endpoint.close()

    def __enter__(self) -> SimVehicle:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    @property
    def error(self) -> BaseException | None:
        """An exception that stopped the simulation thread, if any."""
        return self._error

    @property
    def client_url(self) -> str:
        """pymavlink URL of this vehicle for a client (e.g. ``tcp:127.0.0.1:54321``)."""
        if self.endpoint is None:
            raise RuntimeError("start() the vehicle first")
        return self.endpoint.transport.client_url

    @property
    def mavsdk_url(self) -> str:
        """MAVSDK 4.x URL of this vehicle for a client (e.g. ``tcpout://127.0.0.1:54321``)."""
        if self.endpoint is None:
            raise RuntimeError("start() the vehicle first")
        return self.endpoint.transport.mavsdk_url

    @property
    def port(self) -> int:
        if self.endpoint is None:
            raise RuntimeError("start() the vehicle first")
        return self.endpoint.transport.port

    @property
    def utc_s(self) -> float:
        """The vehicle's UTC [s since the epoch]: wall time at boot + simulated time."""
        return self._utc0_s + self.sim_time_s

    @property
    def mode_name(self) -> str:
        return self._mode_info()[0]

    @property
    def link_stats(self) -> dict[str, int]:
        return dict(self.endpoint.stats) if self.endpoint is not None else {}

    @property
    def mission_stats(self) -> dict[str, int]:
        return dict(self._protocol.stats) if self._protocol is not None else {}

    def mission_items(self) -> list[MissionItem]:
        """The stored mission as the vehicle would report it in a download."""
        with self._lock:
            return self._mission_for_download()

    def set_payload(self, payload_kg: float) -> None:
        """Ground crew loads (or unloads) the parcel: the mass on board becomes ``payload_kg``."""
        if not (math.isfinite(payload_kg) and payload_kg >= 0):
            raise ValueError(f"payload_kg must be >= 0, got {payload_kg!r}")
        with self._lock:
            self._set_payload(payload_kg, "set_payload")

    def wait_until(
        self, predicate: Callable[[SimVehicle], bool], timeout_s: float, poll_s: float = 0.01
    ) -> bool:
        """Poll ``predicate(self)`` until true or ``timeout_s`` wall seconds pass."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                if predicate(self):
                    return True
            if self._error is not None:
                raise RuntimeError("simulation thread failed") from self._error
            time.sleep(poll_s)
        return False

    # ================================================================== thread
    def _run(self) -> None:
        assert self.endpoint is not None
        ep = self.endpoint
        dt = self.config.dt_s
        speedup = float(self.config.speedup)
        wall0 = time.monotonic()
        sim0 = 0.0
        self._started.set()
        try:
            while not self._stop.is_set():
                with self._lock:
                    ep.sim_time_s = self.sim_time_s
                    for msg in ep.receive():
                        try:
                            self._handle(msg)
                        except Exception:  # a malformed request must not kill the vehicle
                            log.exception("handling %s", msg.get_type())
                    ep.flush_delayed()
                    assert self._protocol is not None
                    self._protocol.update()
                    target = sim0 + (time.monotonic() - wall0) * speedup
                    n = 0
                    while self.sim_time_s + dt <= target + 1e-9 and n < 20:
                        self._step(dt)
                        n += 1
                    if n == 20:  # cannot keep up: let simulated time slip instead of bursting
                        wall0, sim0 = time.monotonic(), self.sim_time_s
                    self._flush_statustext()
                next_due = wall0 + (self.sim_time_s + dt - sim0) / speedup
                ep.wait_readable(min(max(next_due - time.monotonic(), 0.0), 0.05))
        except BaseException as exc:  # surfaced through .error / wait_until
            self._error = exc
            log.exception("sitl_mock thread stopped")

    # ================================================================== simulation step
    def _step(self, dt: float) -> None:
        t0 = self.sim_time_s
        for st in [s for s in self._pending_battery_steps if s.at_s <= t0]:
            self._pending_battery_steps.remove(st)
            self._battery_fault(
                st.capacity_fade_frac, st.resistance_growth_frac, st.resistance_factor
            )
        for ts in [x for x in self._pending_foreign if x <= t0]:
            self._pending_foreign.remove(ts)
            self._foreign_upload()
        self._step_energy_j = 0.0
        self._step_infeasible = False
        self._advance_flight(dt)
        power = self._step_energy_j / dt
        reading = self.physics.step(power if not self.dead else 0.0, dt)
        self.sim_time_s = t0 + dt
        self._steps += 1
        self.truth.add_energy(self._step_energy_j, reading.voltage_v * reading.current_a * dt)
        # charge counting as an autopilot's current sensor does
        self.consumed_mah += reading.current_a * dt / 3.6
        self.consumed_wh += reading.voltage_v * reading.current_a * dt / 3600.0
        if reading.current_a > 0.1:
            self._avg_current_a += (reading.current_a - self._avg_current_a) * min(dt / 30.0, 1)
        if self._step_infeasible and not self._infeasible_reported:
            self._infeasible_reported = True
            self._event(
                "thrust_limit",
                f"payload {self.payload_kg:.3f} kg: rotor speed above "
                f"the airframe's maximum; power saturated",
            )
            self._send_statustext(mavlink.MAV_SEVERITY_WARNING, "Potential Thrust Loss")
        if reading.cutoff and not self.dead:
            self._cutoff(reading.voltage_v)
        self._battery_failsafe(reading.voltage_v)
        self._auto_disarm_check()
        if self._steps % self.config.truth_every_n == 0:
            b = self.body
            we, wn = self.config.wind_mps
            ve = b.groundspeed_mps * math.sin(math.radians(b.course_deg))
            vn = b.groundspeed_mps * math.cos(math.radians(b.course_deg))
            self.truth.add_sample(
                TruthSample(
                    time_s=self.sim_time_s,
                    lat_deg=b.lat_deg,
                    lon_deg=b.lon_deg,
                    alt_m=b.alt_m,
                    soc=reading.soc,
                    soc_eff=reading.soc_eff,
                    voltage_v=reading.voltage_v,
                    current_a=reading.current_a,
                    power_w=power,
                    payload_kg=self.payload_kg,
                    mode=self.mode_name,
                    armed=self.armed,
                    groundspeed_mps=b.groundspeed_mps,
                    climb_mps=b.climb_mps,
                    airspeed_mps=math.hypot(ve - we, vn - wn),
                )
            )
        self._telemetry()

    def account(
        self, duration_s: float, groundspeed_mps: float, course_deg: float, climb_mps: float
    ) -> None:
        """Energy of one piece of motion (called by the flight primitives)."""
        if duration_s <= 0:
            return
        if self.dead or not self.armed:
            return
        on_ground = self.landed_state == ON_GROUND and self.body.alt_m <= 1e-6 and climb_mps <= 0.0
        if on_ground:
            self._step_energy_j += self.physics.ground_idle_w * duration_s
            return
        we, wn = self.config.wind_mps
        ve = groundspeed_mps * math.sin(math.radians(course_deg))
        vn = groundspeed_mps * math.cos(math.radians(course_deg))
        airspeed = math.hypot(ve - we, vn - wn)
        p, ok = self.physics.flight_power_w(self.payload_kg, airspeed, climb_mps)
        if not ok:
            self._step_infeasible = True
        self._step_energy_j += p * duration_s

    def _advance_flight(self, dt: float) -> None:
        tau = dt
        guard = 0
        while tau > 1e-9 and guard < 200:
            guard += 1
            if self._prim is None:
                ctrl = self._ctrl
                try:
                    self._prim = next(ctrl)
                except StopIteration:
                    if self._ctrl is ctrl:
                        self._ctrl = self._default_gen()
                    continue
                if self._ctrl is not ctrl:  # the controller switched mode while yielding
                    self._prim = None
                    continue
            used, done = self._prim.advance(self, tau)
            tau -= used
            if done:
                self._prim = None
        if tau > 1e-9:
            Wait(tau).advance(self, tau)

    def _set_ctrl(self, gen: Iterator[Primitive]) -> None:
        self._ctrl = gen
        self._prim = None
