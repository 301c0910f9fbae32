"""Mission transfer (GCS side): upload, download, clear, and the read-back comparison.

Implements the MAVLink mission protocol (mavlink.md 1.2–1.4): every message that needs an
answer gets a timeout (``link.retry_timeout_s``) and is resent at most ``link.max_retries``
times; out-of-sequence and duplicate messages are tolerated; an error MISSION_ACK cancels the
operation and raises :class:`~api.link.errors.MissionRejected` with its MAV_MISSION_RESULT.
ArduPilot specifics: it asks with MISSION_REQUEST (40) as well as _INT, NACKs an out-of-sequence
item with INVALID_SEQUENCE and carries on, and returns home at seq 0 on download.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from api.link import convert
from api.link.errors import LinkError, LinkTimeout, MissionMismatch, MissionRejected
from planner.mission import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_DO_GRIPPER,
    MAV_CMD_NAV_DELAY,
    MAV_CMD_NAV_PAYLOAD_PLACE,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_MISSION,
    MissionItem,
)

if TYPE_CHECKING:
    from api.link.connection import VehicleLink

log = logging.getLogger(__name__)
log.addHandler(logging.NullHandler())

MAV_MISSION_ACCEPTED = 0
MAV_MISSION_INVALID_SEQUENCE = 13
MAV_MISSION_TYPE_MISSION = 0

#: Parameters compared on read-back, per command (others are not stored by every autopilot,
#: e.g. ArduCopter drops yaw and acceptance radius of waypoints).
SIGNIFICANT_PARAMS: dict[int, tuple[str, ...]] = {
    MAV_CMD_DO_CHANGE_SPEED: ("param1", "param2"),
    MAV_CMD_NAV_DELAY: ("param1",),
    MAV_CMD_DO_GRIPPER: ("param1", "param2"),
    MAV_CMD_NAV_PAYLOAD_PLACE: ("param1",),
    MAV_CMD_NAV_WAYPOINT: ("param1",),
}
_FRAME_CLASS = {0: "global", 5: "global", 3: "rel", 6: "rel", 10: "terrain", 11: "terrain"}


def _mission_msg(msg: Any) -> bool:
    return int(getattr(msg, "mission_type", 0) or 0) == MAV_MISSION_TYPE_MISSION


def _validate(items: Sequence[MissionItem]) -> None:
    seqs = [it.seq for it in items]
    if seqs != list(range(len(items))):
        raise ValueError(f"items: seq must be 0..{len(items) - 1} in order, got {seqs}")
    if items and sum(it.current for it in items) != 1:
        raise ValueError("items: exactly one item must have current=1")


def upload(link: VehicleLink, items: Sequence[MissionItem], *, timeout_s: float = 30.0) -> bool:
    """Send the mission; ``True`` on MISSION_ACK(ACCEPTED).

    Returns ``False`` when every item was sent and requests stopped but the final ACK never
    came (it may have been lost: verify by download).

    Raises
    ------
    MissionRejected
        An error MISSION_ACK (result code in ``.result``).
    LinkTimeout
        The vehicle stopped asking before all items were sent, or ``timeout_s`` [wall s] passed.
    """
    _validate(items)
    ts, tc = link._target()
    n = len(items)
    wire = [convert.mission_item_fields(it, ts, tc) for it in items]
    deadline = time.monotonic() + timeout_s
    types = ("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK")
    with link.subscribe(types, _mission_msg) as sub:
        link.send("mission_count_send", ts, tc, n, MAV_MISSION_TYPE_MISSION)
        last_sent: int | None = None
        sent_last = n == 0
        misses = 0
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                if sent_last:
                    return False
                raise LinkTimeout(f"mission upload not finished within {timeout_s:.1f} s")
            try:
                msg = sub.get(min(link.retry_timeout_s, left), "mission request")
            except LinkTimeout:
                misses += 1
                if misses > link.max_retries:
                    if sent_last:
                        return False
                    raise LinkTimeout(
                        f"mission upload stalled after item {last_sent} "
                        f"({link.max_retries} retries)"
                    ) from None
                if last_sent is None:
                    link.send("mission_count_send", ts, tc, n, MAV_MISSION_TYPE_MISSION)
                else:
                    link.send("mission_item_int_send", **wire[last_sent])
                continue
            if msg.get_type() == "MISSION_ACK":
                result = int(msg.type)
                if result == MAV_MISSION_ACCEPTED:
                    if sent_last:
                        return True
                    continue  # a late ACK of an earlier operation
                if result == MAV_MISSION_INVALID_SEQUENCE:
                    # ArduPilot NACKs a duplicate/out-of-order item and carries on: it is alive
                    # and still in the transfer, re-requesting the item it wants once a second
                    # (that request may be lost); not a stall, so keep waiting for it.
                    misses = 0
                    continue
                raise MissionRejected(result, "upload")
            seq = int(msg.seq)
            if not 0 <= seq < n:
                log.debug("vehicle asked for item %d of %d; ignored", seq, n)
                continue
            link.send("mission_item_int_send", **wire[seq])
            last_sent, misses = seq, 0
            if seq == n - 1:
                sent_last = True


def download(link: VehicleLink, *, timeout_s: float = 30.0) -> list[MissionItem]:
    """Read the vehicle's mission (MISSION_REQUEST_LIST → COUNT → REQUEST_INT × n → ACK).

    Raises
    ------
    MissionRejected
        An error MISSION_ACK (e.g. DENIED while another upload is in progress).
    LinkTimeout
        No answer after the retries, or ``timeout_s`` [wall s] passed.
    """
    ts, tc = link._target()
    deadline = time.monotonic() + timeout_s
    types = ("MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_ACK")

    def ask(sub: Any, send: Any, want: Any, what: str) -> Any:
        for _ in range(link.max_retries + 1):
            send()
            end = time.monotonic() + link.retry_timeout_s
            while (left := min(end, deadline) - time.monotonic()) > 0:
                try:
                    msg = sub.get(left, what)
                except LinkTimeout:
                    break
                if msg.get_type() == "MISSION_ACK" and int(msg.type) != MAV_MISSION_ACCEPTED:
                    if int(msg.type) == MAV_MISSION_INVALID_SEQUENCE:
                        # a late NACK of an upload's duplicate item (ArduPilot NACKs an item
                        # it no longer expects, as upload() knows): not this download's answer
                        continue
                    raise MissionRejected(int(msg.type), "download")
                if want(msg):
                    return msg
            if time.monotonic() >= deadline:
                break
        raise LinkTimeout(f"mission download: no {what} after {link.max_retries} retries")

    with link.subscribe(types, _mission_msg) as sub:
        cmsg = ask(
            sub,
            lambda: link.send("mission_request_list_send", ts, tc, MAV_MISSION_TYPE_MISSION),
            lambda m: m.get_type() == "MISSION_COUNT",
            "MISSION_COUNT",
        )
        count = int(cmsg.count)
        items: list[MissionItem] = []
        for seq in range(count):
            msg = ask(
                sub,
                lambda s=seq: link.send(
                    "mission_request_int_send", ts, tc, s, MAV_MISSION_TYPE_MISSION
                ),
                lambda m, s=seq: m.get_type().startswith("MISSION_ITEM") and int(m.seq) == s,
                f"MISSION_ITEM_INT {seq}",
            )
            items.append(convert.decode_mission_item(msg))
        link.send("mission_ack_send", ts, tc, MAV_MISSION_ACCEPTED, MAV_MISSION_TYPE_MISSION)
    return items


def clear(link: VehicleLink, *, timeout_s: float = 10.0) -> None:
    """MISSION_CLEAR_ALL → MISSION_ACK (ArduPilot refuses while flying AUTO: MissionRejected)."""
    ts, tc = link._target()
    deadline = time.monotonic() + timeout_s
    with link.subscribe(["MISSION_ACK"], _mission_msg) as sub:
        for _ in range(link.max_retries + 1):
            link.send("mission_clear_all_send", ts, tc, MAV_MISSION_TYPE_MISSION)
            try:
                ack = sub.get(min(link.retry_timeout_s, deadline - time.monotonic()), "ACK")
            except LinkTimeout:
                if time.monotonic() >= deadline:
                    break
                continue
            if int(ack.type) != MAV_MISSION_ACCEPTED:
                raise MissionRejected(int(ack.type), "clear")
            return
    raise LinkTimeout("no MISSION_ACK to MISSION_CLEAR_ALL")


def compare(
    uploaded: Sequence[MissionItem], downloaded: Sequence[MissionItem], autopilot: str | None
) -> list[str]:
    """Differences between an uploaded and a downloaded mission (empty = the same).

    Tolerant: positions within 2e-7 deg (one degE7 step plus rounding), altitudes within 1 cm
    (ArduPilot stores cm), the command's significant parameters (:data:`SIGNIFICANT_PARAMS`)
    within 1e-3 relative; relative/absolute frames compared by class; ArduPilot's seq 0 is
    home, which the vehicle overwrites, so only its presence is checked.
    """
    diffs: list[str] = []
    if len(uploaded) != len(downloaded):
        return [f"item count: uploaded {len(uploaded)}, vehicle has {len(downloaded)}"]
    for up, down in zip(uploaded, downloaded, strict=True):
        where = f"seq {up.seq}"
        if autopilot == "ardupilot" and up.seq == 0:
            continue  # home: rewritten by ArduPilot
        if up.command != down.command:
            diffs.append(f"{where}: command {up.command} vs {down.command}")
            continue
        positional = up.frame != MAV_FRAME_MISSION
        if positional:
            if _FRAME_CLASS.get(up.frame) != _FRAME_CLASS.get(down.frame):
                diffs.append(f"{where}: frame {up.frame} vs {down.frame}")
            if abs(up.lat_deg - down.lat_deg) > 2e-7 or abs(up.lon_deg - down.lon_deg) > 2e-7:
                diffs.append(
                    f"{where}: position {up.lat_deg, up.lon_deg} vs {down.lat_deg, down.lon_deg}"
                )
            if abs(up.alt_m - down.alt_m) > 0.01:
                diffs.append(f"{where}: alt_m {up.alt_m} vs {down.alt_m}")
        for name in SIGNIFICANT_PARAMS.get(up.command, ()):
            a, b = getattr(up, name), getattr(down, name)
            if not convert.floats_close(a, b, rel=1e-3, abs_=1e-3):
                diffs.append(f"{where}: {name} {a} vs {b}")
    return diffs


def upload_and_verify(
    link: VehicleLink,
    items: Sequence[MissionItem],
    *,
    timeout_s: float = 30.0,
    verify: bool = True,
    attempts: int = 3,
) -> list[MissionItem]:
    """Upload, download and compare; retry the whole transfer up to ``attempts`` times.

    Returns the downloaded mission (or ``items`` with ``verify=False``).

    Raises
    ------
    MissionRejected
        The vehicle refused the mission (not retried: the answer would be the same).
    MissionMismatch
        The read-back still differs after all attempts (names the items).
    LinkTimeout
        The transfer timed out on every attempt.
    """
    last_err: LinkError | None = None
    for attempt in range(1, attempts + 1):
        try:
            acked = upload(link, items, timeout_s=timeout_s)
            if not verify:
                if not acked:
                    raise LinkTimeout("no final MISSION_ACK and verification disabled")
                return list(items)
            got = download(link, timeout_s=timeout_s)
        except MissionRejected:
            raise
        except LinkTimeout as exc:
            last_err = exc
            log.info("mission transfer attempt %d timed out: %s", attempt, exc)
            continue
        diffs = compare(items, got, link.autopilot)
        if not diffs:
            return got
        last_err = MissionMismatch("; ".join(diffs))
        log.info("mission read-back differs (attempt %d): %s", attempt, diffs)
    assert last_err is not None
    raise last_err
