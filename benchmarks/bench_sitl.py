"""sitl_mock benchmarks: mission upload time, CPU cost of many vehicles, accelerated flight.

Run: ``python benchmarks/bench_sitl.py`` (about 40 s). Prints each figure and a ratio against a
baseline measured in the same run:

1. Upload of a 100-item mission from pymavlink over TCP loopback, per personality (target
   <= 1 s). Baseline: the same 100 request/item exchanges against a bare pymavlink responder
   (no vehicle, no simulation) on the same machine.
2. CPU cost of 20 vehicles hovering at once (speedup 1 and 10), as a share of one core.
   Baseline: one vehicle alone; the ratio is CPU(20) / (20 x CPU(1)).
3. A 6-delivery ArduPilot mission at speedup 50: wall time. Baseline: simulated time / 50
   (the clock's own pacing).
"""

from __future__ import annotations

import os
import socket
import sys
import threading
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "sitl_mock"))

from pymavlink.dialects.v20 import common as mavlink  # noqa: E402
from sitl_helpers import HOME, Client, Item, encode, offset  # noqa: E402

from sitl_mock import SimConfig, SimVehicle  # noqa: E402


def _mission(n: int, autopilot: str) -> list[dict[str, object]]:
    rel = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    items = [Item(0, 16, lat=HOME[0], lon=HOME[1])] if autopilot == "ardupilot" else []
    items.append(Item(rel, 22, z=20.0))
    while len(items) < n:
        lat, lon = offset(HOME[0], HOME[1], 3.6 * len(items), 50.0 + len(items))
        items.append(Item(rel, 16, lat=lat, lon=lon, z=20.0))
    return encode(items[:n])


def bench_upload(autopilot: str, n: int = 100, repeats: int = 5) -> float:
    cfg = SimConfig(autopilot=autopilot, connect="tcpin:127.0.0.1:0", home_deg=HOME)
    with SimVehicle(cfg) as veh:
        cli = Client(veh.client_url)
        cli.heartbeat()
        fields = _mission(n, autopilot)
        best = float("inf")
        for _ in range(repeats):
            t0 = time.perf_counter()
            result, _ = cli.upload(fields, timeout_s=10.0)
            dt = time.perf_counter() - t0
            assert result == mavlink.MAV_MISSION_ACCEPTED, result
            best = min(best, dt)
        cli.close()
    return best


def _bare_responder(sock: socket.socket, stop: threading.Event) -> None:
    """Minimal vehicle: answers MISSION_COUNT/ITEM_INT with the next request, nothing else."""
    conn, _ = sock.accept()
    conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    conn.settimeout(0.05)

    class W:
        def write(self, b: bytes) -> None:
            conn.sendall(b)

    mav = mavlink.MAVLink(W(), srcSystem=1, srcComponent=1)
    parser = mavlink.MAVLink(None)
    count = 0
    while not stop.is_set():
        try:
            data = conn.recv(65536)
        except TimeoutError:
            continue
        if not data:
            break
        for m in parser.parse_buffer(data) or []:
            t = m.get_type()
            if t == "HEARTBEAT":
                mav.heartbeat_send(2, 12, 1, 0, 3)
            elif t == "MISSION_COUNT":
                count = m.count
                mav.mission_request_int_send(m.get_srcSystem(), m.get_srcComponent(), 0, 0)
            elif t == "MISSION_ITEM_INT":
                if m.seq + 1 < count:
                    mav.mission_request_int_send(
                        m.get_srcSystem(), m.get_srcComponent(), m.seq + 1, 0
                    )
                else:
                    mav.mission_ack_send(m.get_srcSystem(), m.get_srcComponent(), 0, 0)
    conn.close()


def bench_bare(n: int = 100, repeats: int = 5) -> float:
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    sock.listen(1)
    stop = threading.Event()
    th = threading.Thread(target=_bare_responder, args=(sock, stop), daemon=True)
    th.start()
    cli = Client(f"tcp:127.0.0.1:{sock.getsockname()[1]}")
    cli.heartbeat()
    fields = _mission(n, "px4")
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        result, _ = cli.upload(fields, timeout_s=10.0)
        best = min(best, time.perf_counter() - t0)
        assert result == 0
    cli.close()
    stop.set()
    th.join(2.0)
    sock.close()
    return best


def bench_cpu(n_vehicles: int, speedup: float, seconds: float = 4.0) -> float:
    """Process CPU seconds per wall second with ``n_vehicles`` hovering vehicles."""
    vehicles = []
    for i in range(n_vehicles):
        cfg = SimConfig(
            autopilot="ardupilot" if i % 2 == 0 else "px4",
            connect="tcpin:127.0.0.1:0",
            home_deg=HOME,
            speedup=speedup,
            system_id=1 + i,
        )
        veh = SimVehicle(cfg).start()
        cli = Client(veh.client_url)
        cli.heartbeat()
        if cfg.autopilot == "ardupilot":
            cli.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 4)  # GUIDED
            cli.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            cli.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 20.0)
        else:
            cli.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            cli.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, HOME[2] + 20.0)
        cli.close()
        vehicles.append(veh)
    time.sleep(0.5)
    c0, w0 = time.process_time(), time.perf_counter()
    time.sleep(seconds)
    cpu = (time.process_time() - c0) / (time.perf_counter() - w0)
    flying = sum(1 for v in vehicles if v.body.alt_m > 1.0)
    for v in vehicles:
        v.stop()
    assert flying == n_vehicles, f"only {flying} of {n_vehicles} vehicles airborne"
    return cpu


def bench_six_deliveries() -> tuple[float, float]:
    sys.path.insert(0, str(ROOT / "tests" / "sitl_mock"))
    import test_physics as tp  # the same mission and parameters as the test

    cfg = SimConfig(
        autopilot="ardupilot",
        connect="tcpin:127.0.0.1:0",
        home_deg=HOME,
        speedup=50.0,
        payload_kg=tp.TASKS[0][0],
        load_queue_kg=tuple(w for w, _, _ in tp.TASKS[1:]),
        params=tp.PARAMS,
    )
    with SimVehicle(cfg) as veh:
        cli = Client(veh.client_url)
        cli.heartbeat()
        assert cli.upload(encode(tp._six_delivery_items()))[0] == 0
        t0, s0 = time.perf_counter(), veh.sim_time_s
        cli.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        cli.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 3)
        cli.command(mavlink.MAV_CMD_MISSION_START, 0, 0)
        assert veh.wait_until(lambda v: not v.armed and v.sim_time_s > s0 + 5, 120.0)
        wall = time.perf_counter() - t0
        sim = veh.sim_time_s - s0
        cli.close()
    return wall, sim


def main() -> None:
    print("sitl_mock benchmarks")
    bare = bench_bare()
    print(f"  baseline: 100 request/item exchanges, bare pymavlink responder: {bare * 1e3:7.1f} ms")
    for ap in ("ardupilot", "px4"):
        t = bench_upload(ap)
        print(
            f"  100-item upload, {ap:9s}: {t * 1e3:7.1f} ms (target <= 1000 ms; "
            f"{t / bare:4.1f}x the bare exchange)"
        )
    one = bench_cpu(1, 1.0)
    for speedup in (1.0, 10.0):
        one_s = one if speedup == 1.0 else bench_cpu(1, speedup)
        twenty = bench_cpu(20, speedup)
        print(
            f"  CPU, speedup {speedup:4g}: 1 vehicle {one_s * 100:5.1f} % of a core, "
            f"20 vehicles {twenty * 100:5.1f} % ({twenty / (20 * one_s):4.2f}x 20 x single)"
        )
    wall, sim = bench_six_deliveries()
    print(
        f"  6 deliveries at speedup 50: {sim:6.0f} s simulated in {wall:5.1f} s wall "
        f"({wall / (sim / 50.0):4.2f}x the ideal {sim / 50.0:4.1f} s)"
    )


if __name__ == "__main__":
    main()
