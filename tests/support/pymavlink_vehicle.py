"""A small MAVLink vehicle for tests: heartbeat plus the mission protocol, in a thread.

It speaks MAVLink 2 (pymavlink ``dialects.v20.common``) over its own UDP or TCP
socket on 127.0.0.1, so tests control the addressing exactly:

* ``transport="udp_client"``: sends to ``127.0.0.1:port`` (the GCS listens there,
  MAVSDK ``udpin://127.0.0.1:port``); heartbeats go out from the start.
* ``transport="udp_server"``: binds ``127.0.0.1:0`` (see :attr:`port`) and answers
  whoever wrote last (MAVSDK ``udpout://127.0.0.1:port``); heartbeats start once a
  peer has been heard.
* ``transport="tcp_server"``: listens on ``127.0.0.1:0`` like ArduPilot SITL's
  5760 (MAVSDK ``tcpout://127.0.0.1:port``); one client at a time.

Mission protocol (vehicle side, mission_type 0 only):
upload ``MISSION_COUNT -> (MISSION_REQUEST_INT(seq) -> MISSION_ITEM_INT)* -> MISSION_ACK``
with re-requests on a 0.5 s timeout; download ``MISSION_REQUEST_LIST -> MISSION_COUNT ->
(MISSION_REQUEST_INT -> MISSION_ITEM_INT)* <- MISSION_ACK``.

Behaviour switches (constructor keywords) for failure tests:

* ``reject_seq`` / ``reject_type``: answer item ``reject_seq`` with a MISSION_ACK of
  that MAV_MISSION_RESULT (default MAV_MISSION_INVALID_PARAM3) and drop the upload.
* ``stall_at_seq``: after receiving item ``stall_at_seq`` stop answering the mission
  protocol (heartbeats continue unless ``stall_heartbeats``, which models a dropped link).
* ``alter_on_storage``: ``{seq: {field: value}}`` applied to what is stored, so a
  read-back differs from what was sent.
* ``normalise_like_ardupilot``: behave like ArduPilot Copter's mission storage as
  measured in SITL (research notes ardupilot_sitl.md §3.10 and §6):

  - store: frame 2 -> 0, NAV_WAYPOINT p2..p4 -> 0 and its hold p1 kept as whole
    seconds (uint16, truncated), NAV_LAND p4 -> 1, DO_MOUNT_CONTROL p7 -> 2,
    DO_GIMBAL_MANAGER_PITCHYAW pitch p1 / rates p3, p4 as int8 and yaw p2 as int16,
    truncated toward zero (-1.1048 -> -1, 103.3804 -> 103, -0.855 -> 0), positional
    altitudes truncated toward zero to whole cm, and seq 0 overwritten by the
    vehicle's own home (``real_home``);
  - capacity: 650 rows including home (``capacity_rows``); a MISSION_COUNT above it
    is refused as a whole, before any item is requested, with STATUSTEXT
    "Only 650 items are supported" then MISSION_ACK ``MAV_MISSION_NO_SPACE``
    (GCS_MAVLink ``MissionItemProtocol::handle_mission_count``); the stored mission
    is kept.

  This is written here from the measurements, independently of
  ``exporters.raw.ardupilot_normalised_row``, which the tests check against it.
* ``capacity_rows``: the row limit above (default: 650 with
  ``normalise_like_ardupilot``, else unlimited); set it to model another board.
"""

from __future__ import annotations

import logging
import select
import socket
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

__all__ = ["PymavlinkVehicle", "StoredItem"]

logger = logging.getLogger(__name__)

_REQUEST_RETRY_S = 0.5
_REQUEST_RETRIES = 6
#: ArduPilot Copter's default mission storage, rows including home (measured in SITL).
ARDUPILOT_CAPACITY_ROWS = 650

ITEM_FIELDS = ("seq", "frame", "command", "current", "autocontinue",
               "param1", "param2", "param3", "param4", "x", "y", "z", "mission_type")


def _c_int(value: float) -> float:
    """A float32 parameter stored in a C integer field: truncated toward zero (NaN / inf kept)."""
    v = float(np.float32(value))
    return float(int(v)) if np.isfinite(v) else v


@dataclass(slots=True)
class StoredItem:
    """One MISSION_ITEM_INT as stored by the vehicle (wire values: float32 params, int32 x/y)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = 0

    @classmethod
    def from_msg(cls, msg: Any) -> "StoredItem":
        return cls(**{name: getattr(msg, name) for name in ITEM_FIELDS})


class _Out:
    """File-like sink for ``pymavlink.MAVLink``: writes a packed frame to the current peer."""

    def __init__(self, vehicle: "PymavlinkVehicle") -> None:
        self._vehicle = vehicle

    def write(self, buf: bytes) -> None:
        self._vehicle._send_bytes(buf)


@dataclass(slots=True)
class _Transfer:
    kind: Literal["upload", "download"]
    count: int
    next_seq: int = 0
    last_request_t: float = 0.0
    retries: int = 0
    items: list[StoredItem] = field(default_factory=list)


class PymavlinkVehicle:
    """A MAVLink vehicle (ArduPilot quadrotor heartbeat) serving the mission protocol.

    Use as a context manager; the thread stops on exit. All waits are bounded.

    Parameters
    ----------
    transport : {"udp_client", "udp_server", "tcp_server"}
        Socket role, see the module docstring.
    port : int
        Target port for ``udp_client``; ignored for the server modes (they bind 0).
    autopilot : int
        MAV_AUTOPILOT in the heartbeat (3 ArduPilot, 12 PX4).
    heartbeat_period_s : float
        Heartbeat period, seconds.
    reject_seq, reject_type, stall_at_seq, stall_heartbeats, alter_on_storage,
    normalise_like_ardupilot, real_home, capacity_rows
        Behaviour switches, see the module docstring. ``real_home`` is
        ``(lat_deg, lon_deg, alt_amsl_m)``; ``capacity_rows`` None = 650 with
        ``normalise_like_ardupilot``, else unlimited.
    """

    def __init__(self, *, transport: Literal["udp_client", "udp_server", "tcp_server"] = "udp_client",
                 port: int = 0, autopilot: int = mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                 heartbeat_period_s: float = 0.5,
                 reject_seq: int | None = None,
                 reject_type: int = mavlink2.MAV_MISSION_INVALID_PARAM3,
                 stall_at_seq: int | None = None, stall_heartbeats: bool = False,
                 alter_on_storage: dict[int, dict[str, float | int]] | None = None,
                 normalise_like_ardupilot: bool = False,
                 real_home: tuple[float, float, float] = (-35.3632621, 149.1652374, 584.09),
                 capacity_rows: int | None = None) -> None:
        if transport not in ("udp_client", "udp_server", "tcp_server"):
            raise ValueError(f"transport must be udp_client, udp_server or tcp_server, got {transport!r}")
        if transport == "udp_client" and not 0 < port < 65536:
            raise ValueError(f"udp_client needs a target port in 1..65535, got {port}")
        self.transport = transport
        self.autopilot = autopilot
        self.heartbeat_period_s = heartbeat_period_s
        self.reject_seq = reject_seq
        self.reject_type = reject_type
        self.stall_at_seq = stall_at_seq
        self.stall_heartbeats = stall_heartbeats
        self.alter_on_storage = dict(alter_on_storage or {})
        self.normalise_like_ardupilot = normalise_like_ardupilot
        self.real_home = real_home
        self.capacity_rows = (capacity_rows if capacity_rows is not None
                              else ARDUPILOT_CAPACITY_ROWS if normalise_like_ardupilot else None)
        self.statustexts_sent: list[str] = []        # every STATUSTEXT we sent

        self.stored: list[StoredItem] = []          # the mission on "storage"
        self.received_uploads: list[list[StoredItem]] = []  # every completed upload, as received
        self.acks_sent: list[int] = []               # MAV_MISSION_RESULT of every MISSION_ACK we sent
        self.stalled = threading.Event()             # set when the stall switch fired
        self.peer_heard = threading.Event()

        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._transfer: _Transfer | None = None
        self._stalled = False
        self._peer: tuple[str, int] | None = ("127.0.0.1", port) if transport == "udp_client" else None
        self._tcp_client: socket.socket | None = None
        self._gcs: tuple[int, int] = (0, 0)
        self._mav = mavlink2.MAVLink(_Out(self), srcSystem=1, srcComponent=1)
        self._mav.robust_parsing = True
        self._parser = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        self._parser.robust_parsing = True

        if transport == "tcp_server":
            self._sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self._sock.bind(("127.0.0.1", 0))
            self._sock.listen(1)
        else:
            self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._sock.bind(("127.0.0.1", 0))
        self.port: int = self._sock.getsockname()[1] if transport != "udp_client" else port
        self._thread = threading.Thread(target=self._run, name="pymavlink-vehicle", daemon=True)

    # -- lifecycle ---------------------------------------------------------------------------
    def start(self) -> "PymavlinkVehicle":
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread.ident is not None:
            self._thread.join(timeout=5.0)
        for s in (self._tcp_client, self._sock):
            if s is not None:
                try:
                    s.close()
                except OSError:
                    pass

    def __enter__(self) -> "PymavlinkVehicle":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- io ----------------------------------------------------------------------------------
    def _send_bytes(self, buf: bytes) -> None:
        try:
            if self.transport == "tcp_server":
                if self._tcp_client is not None:
                    self._tcp_client.sendall(buf)
            elif self._peer is not None:
                self._sock.sendto(buf, self._peer)
        except OSError as exc:  # peer gone: a vehicle keeps going
            logger.debug("vehicle send failed: %s", exc)

    def _readable(self) -> list[socket.socket]:
        socks = [self._sock]
        if self._tcp_client is not None:
            socks.append(self._tcp_client)
        r, _, _ = select.select(socks, [], [], 0.02)
        return r

    def _run(self) -> None:
        next_hb = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_hb:
                next_hb = now + self.heartbeat_period_s
                if not (self._stalled and self.stall_heartbeats):
                    self._mav.heartbeat_send(mavlink2.MAV_TYPE_QUADROTOR, self.autopilot,
                                             mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0,
                                             mavlink2.MAV_STATE_STANDBY)
            self._retry_request(now)
            for s in self._readable():
                data = self._receive(s)
                if not data:
                    continue
                try:
                    msgs = self._parser.parse_buffer(data) or []
                except mavlink2.MAVError as exc:
                    logger.debug("vehicle parse error: %s", exc)
                    continue
                for msg in msgs:
                    if msg.get_type() != "BAD_DATA":
                        self._handle(msg)

    def _receive(self, s: socket.socket) -> bytes:
        try:
            if self.transport == "tcp_server":
                if s is self._sock:
                    client, _ = self._sock.accept()
                    if self._tcp_client is not None:
                        self._tcp_client.close()
                    self._tcp_client = client
                    self.peer_heard.set()
                    return b""
                data = s.recv(65536)
                if not data:
                    self._tcp_client = None
                    s.close()
                return data
            data, addr = s.recvfrom(65536)
            if self.transport == "udp_server":
                self._peer = addr
            self.peer_heard.set()
            return data
        except OSError:
            return b""

    # -- mission protocol --------------------------------------------------------------------
    def _handle(self, msg: Any) -> None:
        kind = msg.get_type()
        self._gcs = (msg.get_srcSystem(), msg.get_srcComponent())
        if self._stalled and kind.startswith("MISSION"):
            return
        if kind == "MISSION_COUNT":
            if msg.mission_type != mavlink2.MAV_MISSION_TYPE_MISSION:
                self._ack(mavlink2.MAV_MISSION_UNSUPPORTED, msg.mission_type)
                return
            if msg.count == 0:
                self._commit([])
                self._ack(mavlink2.MAV_MISSION_ACCEPTED)
                return
            if self.capacity_rows is not None and msg.count > self.capacity_rows:
                self._statustext(mavlink2.MAV_SEVERITY_WARNING, f"Only {self.capacity_rows} items are supported")
                self._ack(mavlink2.MAV_MISSION_NO_SPACE)
                return
            self._transfer = _Transfer("upload", msg.count)
            self._request(0)
        elif kind == "MISSION_ITEM_INT":
            self._on_item(msg)
        elif kind == "MISSION_REQUEST_LIST":
            if msg.mission_type != mavlink2.MAV_MISSION_TYPE_MISSION:
                self._mav.mission_count_send(*self._gcs, 0, msg.mission_type)
                return
            with self._lock:
                n = len(self.stored)
            self._transfer = _Transfer("download", n) if n else None
            self._mav.mission_count_send(msg.get_srcSystem(), msg.get_srcComponent(), n, 0)
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._send_stored(msg.seq, msg.get_srcSystem(), msg.get_srcComponent())
        elif kind == "MISSION_ACK":
            if self._transfer is not None and self._transfer.kind == "download":
                self._transfer = None
        elif kind == "MISSION_CLEAR_ALL":
            self._commit([])
            self._ack(mavlink2.MAV_MISSION_ACCEPTED, msg.mission_type)
        elif kind == "COMMAND_LONG":
            self._on_command(msg)

    def _request(self, seq: int) -> None:
        t = self._transfer
        assert t is not None
        t.next_seq = seq
        t.last_request_t = time.monotonic()
        self._mav.mission_request_int_send(*self._gcs, seq, mavlink2.MAV_MISSION_TYPE_MISSION)

    def _retry_request(self, now: float) -> None:
        t = self._transfer
        if t is None or t.kind != "upload" or self._stalled:
            return
        if now - t.last_request_t < _REQUEST_RETRY_S:
            return
        if t.retries >= _REQUEST_RETRIES:
            logger.debug("vehicle: upload abandoned at seq %d", t.next_seq)
            self._transfer = None
            return
        t.retries += 1
        self._request(t.next_seq)

    def _on_item(self, msg: Any) -> None:
        t = self._transfer
        if t is None or t.kind != "upload":
            return
        if msg.seq != t.next_seq:
            if msg.seq < t.next_seq:  # duplicate of one we have: ask for the wanted one again
                self._request(t.next_seq)
            return
        if self.reject_seq is not None and msg.seq == self.reject_seq:
            self._transfer = None
            self._ack(self.reject_type)
            return
        t.items.append(StoredItem.from_msg(msg))
        t.retries = 0
        if self.stall_at_seq is not None and msg.seq == self.stall_at_seq:
            self._stalled = True
            self.stalled.set()
            return
        if msg.seq + 1 < t.count:
            self._request(msg.seq + 1)
            return
        self._transfer = None
        self.received_uploads.append([StoredItem(**{f: getattr(i, f) for f in ITEM_FIELDS}) for i in t.items])
        self._commit(t.items)
        self._ack(mavlink2.MAV_MISSION_ACCEPTED)

    def _statustext(self, severity: int, text: str) -> None:
        self.statustexts_sent.append(text)
        self._mav.statustext_send(severity, text.encode("ascii")[:50])

    def _ack(self, result: int, mission_type: int = mavlink2.MAV_MISSION_TYPE_MISSION) -> None:
        self.acks_sent.append(result)
        self._mav.mission_ack_send(*self._gcs, result, mission_type)

    def _commit(self, items: list[StoredItem]) -> None:
        stored = [StoredItem(**{f: getattr(i, f) for f in ITEM_FIELDS}) for i in items]
        if self.normalise_like_ardupilot:
            stored = [self.stored_like_ardupilot(i) for i in stored]
        for item in stored:
            for name, value in self.alter_on_storage.get(item.seq, {}).items():
                setattr(item, name, value)
        with self._lock:
            self.stored = stored

    def stored_like_ardupilot(self, item: StoredItem) -> StoredItem:
        """What ArduPilot Copter stores for ``item`` (module docstring); changes ``item`` in place."""
        if item.seq == 0:
            lat, lon, alt = self.real_home
            return StoredItem(0, 0, 16, 0, 1, 0.0, 0.0, 0.0, 0.0,
                              round(lat * 1e7), round(lon * 1e7), alt, item.mission_type)
        if item.frame == mavlink2.MAV_FRAME_MISSION:
            item.frame = mavlink2.MAV_FRAME_GLOBAL
        elif item.frame in (0, 3, 5, 6, 10, 11):  # AP_Mission: alt_cm = int32(z * 100.0f)
            item.z = float(np.float32(int(np.float32(item.z) * np.float32(100.0))) * np.float32(0.01))
        if item.command == mavlink2.MAV_CMD_NAV_WAYPOINT:
            item.param1 = _c_int(item.param1)     # Copter: uint16 whole seconds (cmd.p1)
            item.param2 = item.param3 = item.param4 = 0.0
        elif item.command == mavlink2.MAV_CMD_NAV_LAND:
            item.param4 = 1.0
        elif item.command == mavlink2.MAV_CMD_DO_MOUNT_CONTROL:
            item.z = 2.0
        elif item.command == mavlink2.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW:
            # AP_Mission gimbal_manager_pitchyaw_Command: int8 pitch, int16 yaw, int8 rates;
            # C float -> int conversion truncates toward zero (int() does the same)
            item.param1 = _c_int(item.param1)
            item.param2 = _c_int(item.param2)
            item.param3 = _c_int(item.param3)
            item.param4 = _c_int(item.param4)
        item.current = 0
        return item

    def _send_stored(self, seq: int, sysid: int, compid: int) -> None:
        with self._lock:
            items = list(self.stored)
        if not 0 <= seq < len(items):
            self._ack(mavlink2.MAV_MISSION_INVALID_SEQUENCE)
            return
        i = items[seq]
        self._mav.mission_item_int_send(sysid, compid, i.seq, i.frame, i.command, i.current,
                                        i.autocontinue, i.param1, i.param2, i.param3, i.param4,
                                        i.x, i.y, i.z, i.mission_type)

    def _on_command(self, msg: Any) -> None:
        if msg.command == mavlink2.MAV_CMD_REQUEST_MESSAGE and int(msg.param1) == mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION \
                or msg.command == mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._mav.command_ack_send(msg.command, mavlink2.MAV_RESULT_ACCEPTED)
            caps = (mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                    | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)
            self._mav.autopilot_version_send(caps, 0, 0, 0, 0, bytes(8), bytes(8), bytes(8), 0, 0, 1)
        else:
            self._mav.command_ack_send(msg.command, mavlink2.MAV_RESULT_UNSUPPORTED)

    # -- test helpers ------------------------------------------------------------------------
    def wait_peer(self, timeout_s: float) -> bool:
        """Wait (bounded) until a GCS has been heard."""
        return self.peer_heard.wait(timeout_s)

    def stored_items(self) -> list[StoredItem]:
        """A copy of the mission on storage."""
        with self._lock:
            return [StoredItem(**{f: getattr(i, f) for f in ITEM_FIELDS}) for i in self.stored]

