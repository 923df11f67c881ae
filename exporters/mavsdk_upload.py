"""Upload a neutral mission to an autopilot over MAVSDK's MissionRaw, then verify it.

The only module that imports ``mavsdk`` (the 4.x native ctypes binding: no gRPC, no
``mavsdk_server``), and only inside functions. The rows sent are exactly
:func:`exporters.raw.to_raw_items`, so the upload carries the same items as the files.

Sequence (every step bounded in time, see :func:`upload_mission`):

1. check the URL (:func:`parse_connect_url`) and convert the mission;
2. ``Mavsdk(GROUND_STATION).add_any_connection(url)`` and ``first_autopilot(timeout_s)``;
3. refuse a firmware mismatch (an ArduPilot mission has a home row that PX4 would fly);
4. ``MissionRaw.upload_mission(rows)``; a MISSION_ACK error names the item the vehicle
   had just been asked for (seen through MavlinkDirect) and the MAV_MISSION_RESULT;
5. ``download_mission()`` and :func:`exporters.raw.compare_missions`; success only if
   nothing differs beyond what ArduPilot is known to change on storage.

Behaviour of the mavsdk 4.1 binding this relies on (measured, see tests/exporters):
``upload_mission`` / ``download_mission`` block in C with the GIL released and return
on their own after MAVSDK's mission-protocol timeout (about 2.5 s of silence: 0.5 s x
5 retries) with ``MissionRawResult.TIMEOUT``; ``cancel_mission_upload()`` makes a
running upload return ``TRANSFER_CANCELLED``. ``first_autopilot(t)`` returns None after
``t`` seconds. A vehicle NACK (any MISSION_ACK type != 0) comes back as
``INVALID_ARGUMENT`` / ``UNSUPPORTED`` / ``ERROR`` etc. without the seq; the seq is
recovered from the vehicle's MISSION_REQUEST_INT stream.
"""

from __future__ import annotations

import json
import logging
import math
import re
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Literal, TypeVar

from exporters import errors as _errors
from exporters.mission import Mission
from exporters.raw import Difference, RawItem, compare_missions, to_raw_items

__all__ = [
    "UploadError",
    "UploadReport",
    "ConnectTarget",
    "parse_connect_url",
    "upload_mission",
    "check_timeout_s",
    "MAX_TIMEOUT_S",
    "MISSION_RAW_RESULT_TEXT",
]

logger = logging.getLogger(__name__)
_mavsdk_logger = logging.getLogger(__name__ + ".mavsdk")

T = TypeVar("T")

#: What each MAVSDK ``MissionRawResult`` means for the user.
MISSION_RAW_RESULT_TEXT: dict[str, str] = {
    "UNKNOWN": "unknown result",
    "SUCCESS": "success",
    "ERROR": "the vehicle answered with an error",
    "TOO_MANY_MISSION_ITEMS": "the vehicle has no space for this many items",
    "BUSY": "another mission transfer is in progress",
    "TIMEOUT": "the vehicle stopped answering the mission protocol",
    "INVALID_ARGUMENT": "the vehicle refused an item as invalid",
    "UNSUPPORTED": "the vehicle does not support an item (command or frame)",
    "NO_MISSION_AVAILABLE": "the vehicle holds no mission",
    "TRANSFER_CANCELLED": "the transfer was cancelled",
    "FAILED_TO_OPEN_QGC_PLAN": "could not open the .plan file",
    "FAILED_TO_PARSE_QGC_PLAN": "could not parse the .plan file",
    "NO_SYSTEM": "no vehicle connected",
    "DENIED": "the vehicle denied the request",
    "MISSION_TYPE_NOT_CONSISTENT": "items of different mission types",
    "INVALID_SEQUENCE": "items out of sequence",
    "CURRENT_INVALID": "no item, or more than one, is marked current",
    "PROTOCOL_ERROR": "mission protocol error",
    "INT_MESSAGES_NOT_SUPPORTED": "the vehicle does not support MISSION_ITEM_INT",
    "FAILED_TO_OPEN_MISSION_PLANNER_PLAN": "could not open the .waypoints file",
    "FAILED_TO_PARSE_MISSION_PLANNER_PLAN": "could not parse the .waypoints file",
}

#: MAV_MISSION_RESULT values that blame one parameter, and which RawItem field it is.
_ACK_PARAM_FIELD = {6: "param1", 7: "param2", 8: "param3", 9: "param4", 10: "x", 11: "y", 12: "z"}

_ARDUPILOT, _PX4 = "ARDUPILOT", "PX4"
_CONNECT_MARGIN_S = 2.0       # extra wall time allowed beyond MAVSDK's own timeouts
_CANCEL_GRACE_S = 3.0         # wait for a cancelled call to return before abandoning it
_STALE_HEARTBEAT_S = 2.0      # no heartbeat for this long at a timeout = link lost
_NACK_GRACE_S = 0.5           # wait for the raw MISSION_ACK after a failed transfer
_STATUSTEXT_GRACE_S = 0.5     # wait for the "Only N items are supported" STATUSTEXT after NO_SPACE
_MAV_MISSION_NO_SPACE = 4
#: ArduPilot's STATUSTEXT when a MISSION_COUNT exceeds its storage (GCS_MAVLink MissionItemProtocol).
_CAPACITY_RE = re.compile(r"Only (\d+) items are supported")
_PER_ITEM_S = 0.05            # default transfer budget per row on top of timeout_s

# Mavsdk instances whose blocking call did not return even after cancel: they are kept
# alive here (never destroyed under a running C call) until the process exits.
_ABANDONED: list[object] = []


class UploadError(_errors.UploadError):
    """The upload failed or could not be verified.

    A subclass of :class:`exporters.errors.UploadError`, so either name catches it; it
    adds ``seq`` and ``differences`` and always sets ``result`` to a name (str).

    Attributes
    ----------
    result : str
        Result code name: a MAVSDK ``MissionRawResult`` / ``ConnectionResult`` name, a
        MAV_MISSION_RESULT name, or one of ``INVALID_URL``, ``NO_AUTOPILOT``,
        ``EMPTY_MISSION``, ``FIRMWARE_MISMATCH``, ``VERIFY_MISMATCH``, ``DEADLINE``,
        ``MAVSDK_MISSING``, ``INVALID_ARGUMENT`` (a bad timeout).
    origin : str
        The call it came from (``"upload_mission()"``, ``"first_autopilot()"``...).
    seq : int or None
        The row the vehicle refused, when known (ArduPilot row 0 is home).
    differences : tuple of Difference
        For ``VERIFY_MISMATCH``: what came back different.
    """

    def __init__(self, message: str, *, result: str, origin: str, seq: int | None = None,
                 differences: tuple[Difference, ...] = ()) -> None:
        super().__init__(message, result=result, origin=origin)
        self.result: str = result
        self.origin: str = origin
        self.seq = seq
        self.differences = differences


@dataclass(frozen=True, slots=True)
class UploadReport:
    """What an upload did.

    Attributes
    ----------
    n_items : int
        Rows uploaded (ArduPilot: mission items + the home row).
    verified : bool
        True when the read-back matched (False only with ``verify=False``).
    differences : tuple of Difference
        Always empty on success with verification; kept for callers that log it.
    seconds : float
        Wall time of the whole call, seconds.
    autopilot : str
        MAVSDK ``Autopilot`` name the vehicle reported (ARDUPILOT, PX4, GENERIC, UNKNOWN).
    connect_url : str
        The URL used.
    """

    n_items: int
    verified: bool
    differences: tuple[Difference, ...]
    seconds: float
    autopilot: str
    connect_url: str


@dataclass(frozen=True, slots=True)
class ConnectTarget:
    """A checked MAVSDK connection URL."""

    url: str
    scheme: Literal["udpin", "udpout", "tcpin", "tcpout", "serial", "serial_flowcontrol"]
    host: str | None = None
    port: int | None = None
    device: str | None = None
    baud: int | None = None


_HOST = r"(?P<host>[A-Za-z0-9](?:[A-Za-z0-9.\-]*[A-Za-z0-9])?)"
_NET_RE = re.compile(r"^(?P<scheme>udpin|udpout|tcpin|tcpout)://" + _HOST + r":(?P<port>\d{1,5})$")
_SERIAL_RE = re.compile(r"^(?P<scheme>serial|serial_flowcontrol)://(?P<device>/[^:\s]+|COM\d+):(?P<baud>\d+)$")
_URL_HELP = ("use udpin://0.0.0.0:14550 (listen for the vehicle), udpout://127.0.0.1:14550, "
             "tcpout://127.0.0.1:5760 (SITL) or serial:///dev/ttyACM0:57600")


def parse_connect_url(url: str) -> ConnectTarget:
    """Check a MAVSDK connection URL without opening anything.

    Parameters
    ----------
    url : str
        ``udpin://HOST:PORT``, ``udpout://HOST:PORT``, ``tcpin://HOST:PORT``,
        ``tcpout://HOST:PORT``, ``serial://DEVICE:BAUD`` or ``serial_flowcontrol://DEVICE:BAUD``.

    Raises
    ------
    UploadError
        ``result="INVALID_URL"``, with the accepted forms in the message.
    """
    if not isinstance(url, str):
        raise UploadError(f"connection URL must be a string, got {type(url).__name__}; {_URL_HELP}",
                          result="INVALID_URL", origin="parse_connect_url()")
    m = _NET_RE.match(url)
    if m:
        port = int(m["port"])
        if not 1 <= port <= 65535:
            raise UploadError(f"connection URL {url!r}: port {port} is outside 1..65535; {_URL_HELP}",
                              result="INVALID_URL", origin="parse_connect_url()")
        host = m["host"]
        if re.fullmatch(r"[\d.]+", host) and not _is_ipv4(host):
            raise UploadError(f"connection URL {url!r}: {host!r} is not a valid IPv4 address; {_URL_HELP}",
                              result="INVALID_URL", origin="parse_connect_url()")
        return ConnectTarget(url=url, scheme=m["scheme"], host=host, port=port)  # type: ignore[arg-type]
    m = _SERIAL_RE.match(url)
    if m:
        baud = int(m["baud"])
        if baud <= 0:
            raise UploadError(f"connection URL {url!r}: baud rate must be positive; {_URL_HELP}",
                              result="INVALID_URL", origin="parse_connect_url()")
        return ConnectTarget(url=url, scheme=m["scheme"], device=m["device"], baud=baud)  # type: ignore[arg-type]
    raise UploadError(f"malformed connection URL {url!r}; {_URL_HELP}",
                      result="INVALID_URL", origin="parse_connect_url()")


def _is_ipv4(host: str) -> bool:
    parts = host.split(".")
    return len(parts) == 4 and all(p.isdigit() and int(p) <= 255 for p in parts)


# --------------------------------------------------------------------------------------------
# What the vehicle says, seen through MavlinkDirect (callbacks run on MAVSDK's thread).
class _Observer:
    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.last_requested_seq: int | None = None
        self.nack_type: int | None = None
        self.last_heartbeat_t: float | None = None
        self.statustexts: list[str] = []
        self.link_lost = False
        self._t_start = time.monotonic()
        self.nack_seen = threading.Event()
        self.capacity_seen = threading.Event()
        self._capacity: int | None = None

    def on_request(self, msg: Any, _ud: Any) -> None:
        f = _fields(msg)
        if f.get("mission_type", 0) == 0 and "seq" in f:
            with self._lock:
                self.last_requested_seq = int(f["seq"])

    def on_ack(self, msg: Any, _ud: Any) -> None:
        f = _fields(msg)
        if f.get("mission_type", 0) == 0 and int(f.get("type", 0)) != 0:
            with self._lock:
                self.nack_type = int(f["type"])
            self.nack_seen.set()

    def on_heartbeat(self, _msg: Any, _ud: Any) -> None:
        with self._lock:
            self.last_heartbeat_t = time.monotonic()

    def on_statustext(self, msg: Any, _ud: Any) -> None:
        text = str(_fields(msg).get("text", "")).strip()
        if text:
            m = _CAPACITY_RE.search(text)
            with self._lock:
                self.statustexts = (self.statustexts + [text])[-5:]
                if m:
                    self._capacity = int(m.group(1))
            if m:
                self.capacity_seen.set()

    def capacity_rows(self, wait_s: float) -> int | None:
        """The capacity the vehicle announced ("Only N items are supported"), waiting up to ``wait_s``."""
        self.capacity_seen.wait(wait_s)
        with self._lock:
            return self._capacity

    def on_connected(self, connected: bool, _ud: Any) -> None:
        if not connected:
            with self._lock:
                self.link_lost = True

    def reset_transfer(self) -> None:
        with self._lock:
            self.last_requested_seq = None
            self.nack_type = None
        self.nack_seen.clear()

    def heartbeat_age_s(self) -> float:
        """Seconds since the last heartbeat (or since observing started, if none came)."""
        with self._lock:
            t = self.last_heartbeat_t
        return time.monotonic() - (self._t_start if t is None else t)

    def said(self) -> str:
        with self._lock:
            texts = list(self.statustexts)
        return f" Vehicle messages: {' | '.join(texts)}." if texts else ""


def _fields(msg: Any) -> dict[str, Any]:
    try:
        data = json.loads(msg.fields_json)
    except (ValueError, AttributeError):
        return {}
    return data if isinstance(data, dict) else {}


def _mission_result_text(value: int) -> str:
    from pymavlink.dialects.v20 import common as mavlink2

    entry = mavlink2.enums["MAV_MISSION_RESULT"].get(value)
    if entry is None or entry.name.endswith("ENUM_END"):
        return f"MAV_MISSION_RESULT {value}"
    return f"{entry.name} ({entry.description.rstrip('.')})"


def _command_name(command: int) -> str:
    from pymavlink.dialects.v20 import common as mavlink2

    entry = mavlink2.enums["MAV_CMD"].get(command)
    return entry.name if entry is not None else f"MAV_CMD {command}"


# --------------------------------------------------------------------------------------------
def _run_bounded(fn: Callable[[], T], wall_s: float, what: str,
                 cancel: Callable[[], None] | None, keepalive: object) -> T:
    """Run a blocking MAVSDK call in a worker thread with a hard deadline.

    On the deadline ``cancel`` is called (if given) and the call gets a short grace to
    return; if it still does not, ``keepalive`` (the Mavsdk instance) is parked in
    :data:`_ABANDONED` so it is never destroyed under a running C call, and
    ``UploadError(result="DEADLINE")`` is raised.
    """
    box: dict[str, Any] = {}

    def work() -> None:
        try:
            box["value"] = fn()
        except BaseException as exc:  # handed to the caller's thread
            box["error"] = exc

    worker = threading.Thread(target=work, name=f"mavsdk-{what}", daemon=True)
    worker.start()
    try:
        worker.join(wall_s)
    except BaseException:  # e.g. KeyboardInterrupt: stop the call, never destroy under it
        if cancel is not None:
            try:
                cancel()
            except Exception as exc:
                logger.debug("cancel after interrupt failed: %s", exc)
        if worker.is_alive():
            _ABANDONED.append(keepalive)
        raise
    if worker.is_alive():
        if cancel is not None:
            try:
                cancel()
            except Exception as exc:  # the cancel itself failing must not hide the deadline
                logger.debug("cancel after deadline failed: %s", exc)
            worker.join(_CANCEL_GRACE_S)
        if worker.is_alive():
            _ABANDONED.append(keepalive)
            raise UploadError(f"{what} did not return within {wall_s:.1f} s (hard deadline) and could not "
                              "be cancelled; the MAVSDK call was abandoned", result="DEADLINE", origin=what)
        raise UploadError(f"{what} did not finish within {wall_s:.1f} s (hard deadline) and was cancelled; "
                          "the vehicle may hold a partial mission: check the link and upload again",
                          result="TIMEOUT", origin=what)
    if "error" in box:
        raise box["error"]
    return box["value"]


class _MavsdkLogRoute:
    """Send MAVSDK's own log lines to ``logging``, at DEBUG, for the duration of a call.

    MAVSDK prints its own lines (``Connect error: Connection refused`` once a second on a
    dead TCP port, ``Timeout: retries exceeded``, ``MAVSDK version: ...``) to stdout unless a
    log callback takes them.  Every line it reports is a detail of what the one
    :class:`UploadError` message already says, so all of them go to the logger
    ``exporters.mavsdk_upload.mavsdk`` at DEBUG, with MAVSDK's own level in the text
    (``MAVSDK warn: ...``): a command line shows them only when asked to be verbose.
    While an abandoned Mavsdk instance may still run (:data:`_ABANDONED`), the route
    stays subscribed so it never prints on its own.
    """

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled

    def __enter__(self) -> "_MavsdkLogRoute":
        if self.enabled:
            from mavsdk import log_subscribe

            def route(level: Any, message: str, file: str | None, line: int) -> bool:
                name = str(getattr(level, "name", level)).lower()
                where = f" ({file}:{line})" if file else ""
                _mavsdk_logger.debug("MAVSDK %s: %s%s", name, message, where)
                return True

            log_subscribe(route)
        return self

    def __exit__(self, *exc: object) -> None:
        if self.enabled and not _ABANDONED:
            from mavsdk import log_unsubscribe

            log_unsubscribe()


#: Longest wait accepted for the vehicle and for each step of an upload, seconds: an hour is far past any
#: link that still answers (MAVSDK gives up on a silent transfer after about 2.5 s), and a bound keeps a
#: typo such as 1e9 from becoming a command that never ends.
MAX_TIMEOUT_S = 3600.0


def check_timeout_s(value: object, name: str = "timeout_s") -> float:
    """``value`` as seconds in (0, :data:`MAX_TIMEOUT_S`]; ``name`` is how the message calls it.

    Raises
    ------
    UploadError
        ``result = "INVALID_ARGUMENT"``: not a number, not finite, not positive or above the bound.
    """
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or not 0.0 < float(value) <= MAX_TIMEOUT_S:  # type: ignore[arg-type]
        raise UploadError(f"{name} = {value!r} is out of range: give a positive number of seconds, at most "
                          f"{MAX_TIMEOUT_S:g} (allowed (0, {MAX_TIMEOUT_S:g}])", result="INVALID_ARGUMENT",
                          origin="upload_mission()")
    return float(value)  # type: ignore[arg-type]


def _check_timeout(name: str, value: float) -> float:
    return check_timeout_s(value, name)


def upload_mission(mission: Mission, connect_url: str, *, timeout_s: float = 10.0, verify: bool = True,
                   expect_ardupilot_normalisation: bool | None = None,
                   transfer_timeout_s: float | None = None,
                   route_mavsdk_log: bool = True) -> UploadReport:
    """Upload ``mission`` to the autopilot at ``connect_url`` and (by default) verify it.

    Parameters
    ----------
    mission : Mission
        The neutral mission (already validated by the caller's dry run).
    connect_url : str
        MAVSDK URL, see :func:`parse_connect_url`.
    timeout_s : float
        Seconds to wait for the vehicle's first heartbeat, (0, :data:`MAX_TIMEOUT_S` = 3600].
    verify : bool
        Download the mission back and compare it row by row (default True).
    expect_ardupilot_normalisation : bool, optional
        Accept ArduPilot's storage changes on read-back (:mod:`exporters.raw`). Default:
        True exactly when the mission is for ArduPilot and the heartbeat says ArduPilot.
    transfer_timeout_s : float, optional
        Hard wall-time limit for each of the upload and the download, (0, 3600]. Default
        ``timeout_s + 0.05 s`` per row. MAVSDK normally ends a stalled transfer itself
        after ~2.5 s of silence; this is the backstop.
    route_mavsdk_log : bool
        Send MAVSDK's log lines to ``logging`` at DEBUG (logger
        ``exporters.mavsdk_upload.mavsdk``) during the call instead of stdout
        (process-wide while the call runs).

    Returns
    -------
    UploadReport

    Raises
    ------
    exporters.raw.RawMissionError
        The mission cannot be expressed as MISSION_ITEM_INT rows (nothing was sent).
    UploadError
        Malformed URL, no autopilot within ``timeout_s``, firmware mismatch, the vehicle
        refused an item (``seq`` set), the transfer timed out or the link dropped, or the
        read-back differs (``differences`` set). The message says what to do.
    """
    t0 = time.monotonic()
    timeout_s = _check_timeout("timeout_s", timeout_s)
    target = parse_connect_url(connect_url)
    if len(mission) == 0:
        raise UploadError("the mission has no items: nothing to upload (MAVSDK refuses an empty upload with "
                          "NO_MISSION_AVAILABLE; clear a vehicle's mission from a ground station instead)",
                          result="EMPTY_MISSION", origin="upload_mission()")
    rows = to_raw_items(mission)
    transfer_s = (_check_timeout("transfer_timeout_s", transfer_timeout_s) if transfer_timeout_s is not None
                  else timeout_s + _PER_ITEM_S * len(rows))
    try:
        from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk
    except ImportError as exc:
        raise UploadError(f"the 'mavsdk' package (>= 4.1, native binding) is needed to upload: {exc}",
                          result="MAVSDK_MISSING", origin="import mavsdk") from exc

    with _MavsdkLogRoute(route_mavsdk_log):
        sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            result = _run_bounded(lambda: sdk.add_any_connection(target.url), timeout_s + _CONNECT_MARGIN_S,
                                  "add_any_connection()", None, sdk)
            if result != ConnectionResult.SUCCESS:
                raise UploadError(f"could not open {target.url}: {ConnectionResult(result).name}"
                                  f"{_connection_hint(target, ConnectionResult(result).name)}",
                                  result=ConnectionResult(result).name, origin="add_any_connection()")
            system = _run_bounded(lambda: sdk.first_autopilot(timeout_s), timeout_s + _CONNECT_MARGIN_S,
                                  "first_autopilot()", None, sdk)
            if system is None:
                raise UploadError(f"no autopilot heard on {target.url} within {timeout_s:g} s: "
                                  f"{_no_vehicle_hint(target)}",
                                  result="NO_AUTOPILOT", origin="first_autopilot()")
            report = _upload_to_system(system, sdk, mission, rows, target, verify=verify,
                                       expect_norm=expect_ardupilot_normalisation, transfer_s=transfer_s, t0=t0)
        finally:
            if not any(a is sdk for a in _ABANDONED):  # never destroy under a running C call
                sdk.destroy()
    logger.info("uploaded %d rows to %s (%s) in %.2f s, verified=%s", report.n_items, target.url,
                report.autopilot, report.seconds, report.verified)
    return report


def _connection_hint(target: ConnectTarget, result: str) -> str:
    if target.scheme.startswith("serial"):
        return f": is {target.device} present, not used by another program, and readable by you?"
    if result == "BIND_ERROR":
        return f": port {target.port} is already in use (another ground station?)"
    return ""


def _no_vehicle_hint(target: ConnectTarget) -> str:
    if target.scheme == "udpin":
        return "is the vehicle/SITL running and sending to this port?"
    if target.scheme == "udpout":
        return f"is the vehicle/SITL listening on {target.host}:{target.port}?"
    if target.scheme == "tcpout":
        return f"is the vehicle/SITL accepting TCP connections on {target.host}:{target.port}?"
    if target.scheme == "tcpin":
        return f"is the vehicle connecting to {target.host}:{target.port}?"
    return f"is the autopilot on {target.device} at {target.baud} baud and powered?"


def _upload_to_system(system: Any, sdk: Any, mission: Mission, rows: list[RawItem], target: ConnectTarget, *,
                      verify: bool, expect_norm: bool | None, transfer_s: float, t0: float) -> UploadReport:
    from mavsdk.plugins.mavlink_direct import MavlinkDirect
    from mavsdk.plugins.mission_raw import MissionItem, MissionRaw, MissionRawError

    autopilot = system.autopilot_type().name
    if mission.firmware == "ardupilot" and autopilot == _PX4:
        raise UploadError("the mission was built for ArduPilot (row 0 = home placeholder) but the vehicle "
                          "reports PX4, which would fly row 0 as a waypoint: rebuild it with firmware 'px4'",
                          result="FIRMWARE_MISMATCH", origin="autopilot_type()")
    if mission.firmware == "px4" and autopilot == _ARDUPILOT:
        raise UploadError("the mission was built for PX4 (no home row) but the vehicle reports ArduPilot, "
                          "which would overwrite the first item with its home: rebuild it with firmware "
                          "'ardupilot'", result="FIRMWARE_MISMATCH", origin="autopilot_type()")
    if autopilot not in (_ARDUPILOT, _PX4):
        logger.warning("vehicle on %s reports autopilot %s; uploading the %s mission as is",
                       target.url, autopilot, mission.firmware)
    normalise = (mission.firmware == "ardupilot" and autopilot == _ARDUPILOT) if expect_norm is None \
        else bool(expect_norm)

    obs = _Observer()
    direct = MavlinkDirect(system)
    for name, cb in (("MISSION_REQUEST_INT", obs.on_request), ("MISSION_REQUEST", obs.on_request),
                     ("MISSION_ACK", obs.on_ack), ("HEARTBEAT", obs.on_heartbeat),
                     ("STATUSTEXT", obs.on_statustext)):
        direct.subscribe_message(name, cb)
    system.subscribe_is_connected(obs.on_connected)
    plugin = MissionRaw(system)
    items = [MissionItem(r.seq, r.frame, r.command, r.current, r.autocontinue, r.param1, r.param2,
                         r.param3, r.param4, r.x, r.y, r.z, r.mission_type) for r in rows]

    try:
        _run_bounded(lambda: plugin.upload_mission(items), transfer_s, "upload_mission()",
                     plugin.cancel_mission_upload, sdk)
    except MissionRawError as exc:
        raise _transfer_error(exc, obs, mission, rows, target, "upload") from None
    logger.debug("upload of %d rows accepted by %s", len(rows), target.url)

    if not verify:
        return UploadReport(n_items=len(rows), verified=False, differences=(), seconds=time.monotonic() - t0,
                            autopilot=autopilot, connect_url=target.url)
    obs.reset_transfer()
    try:
        got = _run_bounded(plugin.download_mission, transfer_s, "download_mission()",
                           plugin.cancel_mission_download, sdk)
    except MissionRawError as exc:
        raise _transfer_error(exc, obs, mission, rows, target, "read-back") from None
    diffs = tuple(compare_missions(rows, got, mission.firmware, expect_ardupilot_normalisation=normalise))
    if diffs:
        shown = "; ".join(str(d) for d in diffs[:8]) + (f"; ... {len(diffs) - 8} more" if len(diffs) > 8 else "")
        raise UploadError(f"the vehicle on {target.url} accepted the upload but holds a different mission "
                          f"({len(diffs)} difference(s): {shown}). Do not fly it; upload again or inspect "
                          f"the vehicle's mission in a ground station.",
                          result="VERIFY_MISMATCH", origin="download_mission()", differences=diffs)
    return UploadReport(n_items=len(rows), verified=True, differences=(), seconds=time.monotonic() - t0,
                        autopilot=autopilot, connect_url=target.url)


def _no_space_error(obs: _Observer, mission: Mission, rows: list[RawItem], target: ConnectTarget, name: str,
                    origin: str) -> UploadError:
    """MAV_MISSION_NO_SPACE: the rows sent, the vehicle's limit (from its STATUSTEXT) and what to set."""
    limit = obs.capacity_rows(_STATUSTEXT_GRACE_S)
    n = len(rows)
    if mission.firmware == "ardupilot":
        sent = f"{n} rows ({n - 1} mission items + the home row)"
        holds = (f"it holds at most {limit} rows (it said \"Only {limit} items are supported\")"
                 if limit is not None else "its limit is not known (it sent no \"Only N items are supported\")")
        todo = ("On ArduPilot, set BRD_SD_MISSION (kB of SD card for mission storage, then reboot) to store more, "
                "and set mission.max_items to the new capacity; or keep mission.max_items at or below the "
                "vehicle's capacity (unset = the stock 650 rows) so that missionplan splits the plan into "
                "flights that fit")
    else:
        sent = f"{n} items"
        holds = (f"it holds at most {limit} items" if limit is not None else "its limit is not known")
        todo = ("PX4 default NuttX builds hold 500 items: set mission.max_items to the vehicle's capacity so that "
                "missionplan splits the plan into flights that fit")
    return UploadError(f"the vehicle on {target.url} has no space for this mission: it was sent {sent}, {holds}. "
                       f"{todo} (MAV_MISSION_NO_SPACE, MAVSDK {name} from {origin}).{obs.said()}",
                       result="MAV_MISSION_NO_SPACE", origin=origin, seq=None)


def _item_name(seq: int, mission: Mission, rows: list[RawItem]) -> str:
    if not 0 <= seq < len(rows):
        return f"seq {seq}"
    offset = 1 if mission.firmware == "ardupilot" else 0
    if offset and seq == 0:
        return "seq 0 (the home placeholder)"
    item = mission.items[seq - offset]
    label = f", {item.label!r}" if item.label else ""
    return f"seq {seq} ({_command_name(rows[seq].command)}{label})"


def _transfer_error(exc: Any, obs: _Observer, mission: Mission, rows: list[RawItem], target: ConnectTarget,
                    phase: str) -> UploadError:
    name = exc.result.name
    origin = exc.origin
    if name not in ("TIMEOUT", "TRANSFER_CANCELLED", "NO_SYSTEM"):
        # MAVSDK delivers its result and the raw MISSION_ACK on different callbacks: give
        # the MISSION_ACK a moment to arrive so the error can name the refused item.
        obs.nack_seen.wait(_NACK_GRACE_S)
    meaning = MISSION_RAW_RESULT_TEXT.get(name, name)
    seq = obs.last_requested_seq
    if obs.nack_type == _MAV_MISSION_NO_SPACE:
        return _no_space_error(obs, mission, rows, target, name, origin)
    if obs.nack_type is not None:
        ack = obs.nack_type
        where = _item_name(seq, mission, rows) if seq is not None else "the mission as a whole"
        detail = ""
        field = _ACK_PARAM_FIELD.get(ack)
        if field is not None and seq is not None and 0 <= seq < len(rows):
            detail = f"; sent {field} = {getattr(rows[seq], field)!r}"
        from pymavlink.dialects.v20 import common as mavlink2

        ack_name = mavlink2.enums["MAV_MISSION_RESULT"][ack].name if ack in mavlink2.enums["MAV_MISSION_RESULT"] \
            else str(ack)
        return UploadError(f"the vehicle on {target.url} rejected {where}: {_mission_result_text(ack)}{detail} "
                           f"(MAVSDK {name} from {origin}).{obs.said()}",
                           result=ack_name, origin=origin, seq=seq)
    if name == "TIMEOUT":
        age = obs.heartbeat_age_s()
        at = f" after the vehicle asked for {_item_name(seq, mission, rows)}" if seq is not None else ""
        if obs.link_lost or age > _STALE_HEARTBEAT_S:
            heard = f"no heartbeat for {age:.1f} s"
            return UploadError(f"link to the vehicle on {target.url} lost during the {phase}{at} ({heard}); "
                               f"the vehicle may hold a partial mission: check the radio link and upload again",
                               result="TIMEOUT", origin=origin, seq=seq)
        return UploadError(f"the {phase} to {target.url} timed out{at}: {meaning}, although it still sends "
                           f"heartbeats; the vehicle may hold a partial mission: upload again.{obs.said()}",
                           result="TIMEOUT", origin=origin, seq=seq)
    return UploadError(f"the {phase} to {target.url} failed: {name} ({meaning}) from {origin}.{obs.said()}",
                       result=name, origin=origin, seq=seq)
