"""exporters.mavsdk_upload against real MAVLink peers on 127.0.0.1.

Vehicles used (all real MAVLink, no mocks):
* MAVSDK's own MissionRawServer (a second Mavsdk instance, ComponentType.AUTOPILOT);
* tests/exporters/pymavlink_vehicle.py (ArduPilot heartbeat, mission protocol, failure switches).

Every wait is bounded: uploads run in a thread joined with a generous limit, so a hang
fails the test instead of blocking the suite (a liveness bound, not a timing assertion).
"""

from __future__ import annotations

import math
import socket
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest

from exporters.mission import HomePosition, Mission, MissionItem
from exporters.mavsdk_upload import (
    MISSION_RAW_RESULT_TEXT,
    UploadError,
    UploadReport,
    parse_connect_url,
    upload_mission,
)
from exporters.raw import RAW_FIELDS, compare_missions, to_raw_items

from pymavlink_vehicle import PymavlinkVehicle

HOME = HomePosition(lat_deg=-35.3632621, lon_deg=149.1652374, alt_amsl_m=584.09)
LIVENESS_S = 25.0  # an upload call that has not returned by then is a hang


def _mission(firmware: str = "ardupilot", n_viewpoints: int = 4) -> Mission:
    items = [MissionItem(command=22, frame=3, param4=math.nan, z_alt_m=10.0, label="takeoff")]
    for i in range(n_viewpoints):
        items += [
            MissionItem(command=16, frame=3, param1=2.0, param4=math.nan, x_lat_deg=HOME.lat_deg + 1e-5 * i,
                        y_lon_deg=HOME.lon_deg + 2e-5, z_alt_m=12.5 + 0.137 * i, label=f"viewpoint {i}"),
            MissionItem(command=1000, frame=2, param1=-30.0 - i, param2=45.0, x_lat_deg=16.0, label=f"gimbal {i}"),
            MissionItem(command=2000, frame=2, param3=1.0, z_alt_m=math.nan, label=f"photo {i}"),
        ]
    items.append(MissionItem(command=21, frame=3, x_lat_deg=HOME.lat_deg, y_lon_deg=HOME.lon_deg, label="land"))
    return Mission(home=HOME, items=tuple(items), firmware=firmware)


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _bounded(call: Callable[[], UploadReport]) -> UploadReport:
    """Run ``call`` in a thread; fail (not hang) if it does not return within LIVENESS_S."""
    box: dict[str, Any] = {}

    def run() -> None:
        try:
            box["value"] = call()
        except BaseException as exc:
            box["error"] = exc

    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(LIVENESS_S)
    assert not t.is_alive(), f"upload_mission did not return within {LIVENESS_S} s"
    if "error" in box:
        raise box["error"]
    return box["value"]


def _rows_equal_exactly(sent: list[Any], got: list[Any]) -> None:
    assert len(sent) == len(got)
    for s, g in zip(sent, got):
        for name in RAW_FIELDS:
            a, b = getattr(s, name), getattr(g, name)
            if isinstance(a, float) and math.isnan(a):
                assert math.isnan(b), (s.seq, name, a, b)
            else:
                assert a == pytest.approx(b, rel=1e-7, abs=0), (s.seq, name, a, b)


# --- no network -----------------------------------------------------------------------------

@pytest.mark.parametrize("url", ["udpin://0.0.0.0:14550", "udpout://127.0.0.1:14550", "tcpout://127.0.0.1:5760",
                                 "tcpin://0.0.0.0:5760", "serial:///dev/ttyACM0:57600",
                                 "serial_flowcontrol:///dev/ttyUSB0:921600", "udpout://localhost:14550"])
def test_parse_connect_url__accepts_mavsdk_forms(url: str) -> None:
    target = parse_connect_url(url)
    assert target.url == url and url.startswith(target.scheme + "://")


def test_parse_connect_url__fields() -> None:
    t = parse_connect_url("serial:///dev/ttyACM0:57600")
    assert (t.device, t.baud, t.host, t.port) == ("/dev/ttyACM0", 57600, None, None)
    t = parse_connect_url("tcpout://127.0.0.1:5760")
    assert (t.scheme, t.host, t.port) == ("tcpout", "127.0.0.1", 5760)


@pytest.mark.parametrize(("url", "match"), [
    ("udp://:14550", "malformed connection URL 'udp://:14550'"),
    ("udpin:/0.0.0.0:14550", "malformed connection URL"),
    ("udpin://0.0.0.0", "malformed connection URL"),
    ("udpin://0.0.0.0:99999", "port 99999 is outside 1..65535"),
    ("udpin://0.0.0.0:0", "port 0 is outside 1..65535"),
    ("tcpout://300.1.1.1:5760", "'300.1.1.1' is not a valid IPv4 address"),
    ("serial:///dev/ttyACM0", "malformed connection URL"),
    ("serial:///dev/ttyACM0:fast", "malformed connection URL"),
    ("http://127.0.0.1:14550", "malformed connection URL"),
    ("", "malformed connection URL ''"),
])
def test_parse_connect_url__malformed_refused(url: str, match: str) -> None:
    with pytest.raises(UploadError, match=match) as info:
        parse_connect_url(url)
    assert info.value.result == "INVALID_URL"
    assert "udpin://0.0.0.0:14550" in str(info.value)  # the message teaches the accepted forms


def test_upload_mission__malformed_url_refused_before_connecting() -> None:
    with pytest.raises(UploadError, match="malformed connection URL 'udpin//x:1'") as info:
        upload_mission(_mission(), "udpin//x:1")
    assert info.value.origin == "parse_connect_url()"


def test_upload_mission__empty_mission_refused() -> None:
    with pytest.raises(UploadError, match="the mission has no items: nothing to upload") as info:
        upload_mission(Mission(home=HOME, firmware="px4"), "udpin://127.0.0.1:14550")
    assert info.value.result == "EMPTY_MISSION"


@pytest.mark.parametrize("timeout_s", [0.0, -1.0, math.nan, math.inf, 1e9, 3600.001])
def test_upload_mission__bad_timeout_refused(timeout_s: float) -> None:
    with pytest.raises(UploadError, match=r"timeout_s = .* is out of range: give a positive number of seconds, at "
                                          r"most 3600 \(allowed \(0, 3600\]\)") as info:
        upload_mission(_mission(), "udpin://127.0.0.1:14550", timeout_s=timeout_s)
    assert info.value.result == "INVALID_ARGUMENT"
    with pytest.raises(UploadError, match=r"transfer_timeout_s = "):
        upload_mission(_mission(), "udpin://127.0.0.1:14550", transfer_timeout_s=timeout_s)


def test_mission_raw_result_text__covers_every_mavsdk_result() -> None:
    from mavsdk.plugins.mission_raw import MissionRawResult

    assert {r.name for r in MissionRawResult} - {"NEXT"} <= set(MISSION_RAW_RESULT_TEXT)


def test_imports__mavsdk_loaded_lazily() -> None:
    code = ("import sys, exporters.raw, exporters.mavsdk_upload; "
            "print('mavsdk' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.strip() == "False"


# --- MAVSDK MissionRawServer as the vehicle ---------------------------------------------------

@pytest.mark.network
@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_upload_mission__mavsdk_server_receives_exact_items(firmware: str) -> None:
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.mission_raw_server import MissionRawServer, MissionRawServerResult

    mission = _mission(firmware)
    port = _free_udp_port()
    received: list[tuple[Any, list[Any]]] = []
    got_it = threading.Event()

    def on_mission(result: Any, plan: Any, _ud: Any) -> None:
        received.append((result, list(plan.mission_items)))
        got_it.set()

    with Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT)) as vehicle:
        assert vehicle.add_any_connection(f"udpout://127.0.0.1:{port}") == 0
        server = MissionRawServer(vehicle.server_component())
        server.subscribe_incoming_mission(on_mission)
        report = _bounded(lambda: upload_mission(mission, f"udpin://127.0.0.1:{port}", timeout_s=5.0))
        assert got_it.wait(5.0)

    sent = to_raw_items(mission)
    assert len(received) == 1
    result, items = received[0]
    assert result == MissionRawServerResult.SUCCESS
    _rows_equal_exactly(sent, items)
    assert math.isnan(items[2 if firmware == "ardupilot" else 1].param4)  # NAV_WAYPOINT p4 NaN survived
    assert report.verified and report.n_items == len(sent) and report.differences == ()
    assert report.autopilot == "GENERIC"  # what MAVSDK's server component reports


# --- pymavlink vehicle ------------------------------------------------------------------------

@pytest.mark.network
def test_upload_mission__pymavlink_vehicle_stores_exact_items() -> None:
    mission = _mission()
    port = _free_udp_port()
    with PymavlinkVehicle(transport="udp_client", port=port) as vehicle:
        report = _bounded(lambda: upload_mission(mission, f"udpin://127.0.0.1:{port}", timeout_s=5.0))
    sent = to_raw_items(mission)
    assert report.verified and report.autopilot == "ARDUPILOT" and report.n_items == len(sent)
    assert len(vehicle.received_uploads) == 1
    _rows_equal_exactly(sent, vehicle.received_uploads[0])
    assert vehicle.acks_sent == [0]


@pytest.mark.network
def test_upload_mission__udpout_to_listening_vehicle() -> None:
    mission = _mission("ardupilot", n_viewpoints=1)
    with PymavlinkVehicle(transport="udp_server") as vehicle:
        report = _bounded(lambda: upload_mission(mission, f"udpout://127.0.0.1:{vehicle.port}", timeout_s=5.0))
    assert report.verified
    _rows_equal_exactly(to_raw_items(mission), vehicle.stored_items())


@pytest.mark.network
def test_upload_mission__tcpout_to_sitl_like_vehicle() -> None:
    mission = _mission("ardupilot", n_viewpoints=1)
    with PymavlinkVehicle(transport="tcp_server") as vehicle:
        report = _bounded(lambda: upload_mission(mission, f"tcpout://127.0.0.1:{vehicle.port}", timeout_s=5.0))
    assert report.verified
    _rows_equal_exactly(to_raw_items(mission), vehicle.stored_items())


@pytest.mark.network
def test_upload_mission__px4_mission_to_px4_vehicle_has_no_home_row() -> None:
    mission = _mission("px4", n_viewpoints=1)
    port = _free_udp_port()
    with PymavlinkVehicle(transport="udp_client", port=port, autopilot=12) as vehicle:
        report = _bounded(lambda: upload_mission(mission, f"udpin://127.0.0.1:{port}", timeout_s=5.0))
    assert report.autopilot == "PX4" and report.n_items == len(mission)
    assert vehicle.stored_items()[0].command == 22


@pytest.mark.network
def test_upload_mission__altered_on_storage_fails_loudly() -> None:
    mission = _mission()
    port = _free_udp_port()
    with PymavlinkVehicle(transport="udp_client", port=port, alter_on_storage={6: {"param1": -90.0}}):
        with pytest.raises(UploadError, match=r"holds a different mission \(1 difference\(s\): "
                                              r"seq 6 param1: sent -31.0, got -90.0\)\. Do not fly it") as info:
            _bounded(lambda: upload_mission(mission, f"udpin://127.0.0.1:{port}", timeout_s=5.0))
    err = info.value
    assert err.result == "VERIFY_MISMATCH" and err.origin == "download_mission()"
    assert [(d.seq, d.field) for d in err.differences] == [(6, "param1")]


@pytest.mark.network
def test_upload_mission__rejected_item_named() -> None:
    mission = _mission()
    port = _free_udp_port()
    with PymavlinkVehicle(transport="udp_client", port=port, reject_seq=4) as vehicle:
        with pytest.raises(UploadError, match=r"rejected seq 4 \(MAV_CMD_IMAGE_START_CAPTURE, 'photo 0'\): "
                                              r"MAV_MISSION_INVALID_PARAM3 \(param3 has an invalid value\); "
                                              r"sent param3 = 1.0 \(MAVSDK INVALID_ARGUMENT from upload_mission\(\)\)"
                           ) as info:
            _bounded(lambda: upload_mission(mission, f"udpin://127.0.0.1:{port}", timeout_s=5.0))
    assert info.value.seq == 4 and info.value.result == "MAV_MISSION_INVALID_PARAM3"
    assert vehicle.acks_sent == [8] and vehicle.received_uploads == []


@pytest.mark.network
def test_upload_mission__rejected_home_row_named() -> None:
    port = _free_udp_port()
    with PymavlinkVehicle(transport="udp_client", port=port, reject_seq=0, reject_type=2):
        with pytest.raises(UploadError, match=r"rejected seq 0 \(the home placeholder\): "
                                              r"MAV_MISSION_UNSUPPORTED_FRAME") as info:
            _bounded(lambda: upload_mission(_mission(), f"udpin://127.0.0.1:{port}", timeout_s=5.0))
    assert info.value.seq == 0


@pytest.mark.network
def test_upload_mission__vehicle_stops_answering_gives_timeout() -> None:
    port = _free_udp_port()
    with PymavlinkVehicle(transport="udp_client", port=port, stall_at_seq=3) as vehicle:
        with pytest.raises(UploadError, match=r"the upload to udpin://127\.0\.0\.1:\d+ timed out after the vehicle "
                                              r"asked for seq 3 .*still sends heartbeats") as info:
            _bounded(lambda: upload_mission(_mission(), f"udpin://127.0.0.1:{port}", timeout_s=5.0))
        assert vehicle.stalled.is_set()
    assert info.value.result == "TIMEOUT" and info.value.origin == "upload_mission()"
    assert vehicle.received_uploads == []


@pytest.mark.network
def test_upload_mission__link_dropped_mid_upload() -> None:
    port = _free_udp_port()
    with PymavlinkVehicle(transport="udp_client", port=port, stall_at_seq=2, stall_heartbeats=True):
        with pytest.raises(UploadError, match=r"link to the vehicle on udpin://127\.0\.0\.1:\d+ lost during the "
                                              r"upload after the vehicle asked for seq 2 .*no heartbeat for") as info:
            _bounded(lambda: upload_mission(_mission(), f"udpin://127.0.0.1:{port}", timeout_s=5.0))
    assert info.value.result == "TIMEOUT"


@pytest.mark.network
def test_upload_mission__hard_deadline_cancels_transfer() -> None:
    # transfer_timeout_s below MAVSDK's own ~2.5 s protocol timeout: our deadline fires first
    port = _free_udp_port()
    with PymavlinkVehicle(transport="udp_client", port=port, stall_at_seq=1):
        with pytest.raises(UploadError, match=r"upload_mission\(\) did not finish within 1\.0 s \(hard deadline\) "
                                              r"and was cancelled") as info:
            _bounded(lambda: upload_mission(_mission(), f"udpin://127.0.0.1:{port}", timeout_s=5.0,
                                            transfer_timeout_s=1.0))
    assert info.value.result == "TIMEOUT"


@pytest.mark.network
def test_upload_mission__ardupilot_normalisation_accepted() -> None:
    mission = _mission()
    port = _free_udp_port()
    with PymavlinkVehicle(transport="udp_client", port=port, normalise_like_ardupilot=True) as vehicle:
        report = _bounded(lambda: upload_mission(mission, f"udpin://127.0.0.1:{port}", timeout_s=5.0))
    assert report.verified
    stored = vehicle.stored_items()
    assert stored[3].frame == 0 and stored[2].param4 == 0.0 and stored[0].x == round(-35.3632621e7)
    assert stored[5].z == pytest.approx(12.63, abs=1e-5)  # 12.637 m sent, stored as 1263 cm
    assert compare_missions(to_raw_items(mission), stored, "ardupilot")  # differs strictly ...
    assert not compare_missions(to_raw_items(mission), stored, "ardupilot",
                                expect_ardupilot_normalisation=True)  # ... but only as ArduPilot does


@pytest.mark.network
def test_upload_mission__ardupilot_normalisation_refused_when_not_expected() -> None:
    port = _free_udp_port()
    with PymavlinkVehicle(transport="udp_client", port=port, normalise_like_ardupilot=True):
        with pytest.raises(UploadError, match=r"seq 3 frame: sent 2, got 0") as info:
            _bounded(lambda: upload_mission(_mission(), f"udpin://127.0.0.1:{port}", timeout_s=5.0,
                                            expect_ardupilot_normalisation=False))
    assert info.value.result == "VERIFY_MISMATCH"
    assert ("frame", 3) in {(d.field, d.seq) for d in info.value.differences}


@pytest.mark.network
def test_upload_mission__no_verify_skips_download() -> None:
    port = _free_udp_port()
    with PymavlinkVehicle(transport="udp_client", port=port, alter_on_storage={1: {"z": 99.0}}):
        report = _bounded(lambda: upload_mission(_mission(), f"udpin://127.0.0.1:{port}", timeout_s=5.0,
                                                 verify=False))
    assert not report.verified and report.differences == ()


@pytest.mark.network
@pytest.mark.parametrize(("mission_fw", "vehicle_autopilot", "match"), [
    ("ardupilot", 12, "built for ArduPilot .* vehicle reports PX4"),
    ("px4", 3, "built for PX4 .* vehicle reports ArduPilot"),
])
def test_upload_mission__firmware_mismatch_refused(mission_fw: str, vehicle_autopilot: int, match: str) -> None:
    port = _free_udp_port()
    with PymavlinkVehicle(transport="udp_client", port=port, autopilot=vehicle_autopilot) as vehicle:
        with pytest.raises(UploadError, match=match) as info:
            _bounded(lambda: upload_mission(_mission(mission_fw), f"udpin://127.0.0.1:{port}", timeout_s=5.0))
    assert info.value.result == "FIRMWARE_MISMATCH"
    assert vehicle.received_uploads == [] and vehicle.acks_sent == []


@pytest.mark.network
def test_upload_mission__large_mission() -> None:
    mission = _mission(n_viewpoints=150)  # home + takeoff + 450 + land = 453 rows
    port = _free_udp_port()
    with PymavlinkVehicle(transport="udp_client", port=port) as vehicle:
        report = _bounded(lambda: upload_mission(mission, f"udpin://127.0.0.1:{port}", timeout_s=5.0))
    assert report.verified and report.n_items == 453
    _rows_equal_exactly(to_raw_items(mission), vehicle.received_uploads[0])


@pytest.mark.network
def test_upload_mission__no_vehicle_udpin() -> None:
    port = _free_udp_port()
    url = f"udpin://127.0.0.1:{port}"
    with pytest.raises(UploadError, match=rf"no autopilot heard on {url} within 1\.5 s: is the vehicle/SITL "
                                          r"running and sending to this port\?") as info:
        _bounded(lambda: upload_mission(_mission(), url, timeout_s=1.5))
    assert info.value.result == "NO_AUTOPILOT" and info.value.origin == "first_autopilot()"


@pytest.mark.network
def test_upload_mission__no_vehicle_tcpout() -> None:
    url = f"tcpout://127.0.0.1:{_free_tcp_port()}"
    with pytest.raises(UploadError, match=rf"no autopilot heard on {url} within 1 s: is the vehicle/SITL "
                                          r"accepting TCP connections"):
        _bounded(lambda: upload_mission(_mission(), url, timeout_s=1.0))


@pytest.mark.network
def test_upload_mission__missing_serial_device() -> None:
    with pytest.raises(UploadError, match=r"could not open serial:///dev/ttyNOPE0:57600: CONNECTION_ERROR: "
                                          r"is /dev/ttyNOPE0 present") as info:
        _bounded(lambda: upload_mission(_mission(), "serial:///dev/ttyNOPE0:57600", timeout_s=1.0))
    assert info.value.origin == "add_any_connection()"


def test_upload_error__is_the_package_upload_error() -> None:
    import exporters.errors

    err = UploadError("x", result="TIMEOUT", origin="upload_mission()", seq=3)
    assert isinstance(err, exporters.errors.UploadError)
    assert (err.result, err.origin, err.seq, err.differences) == ("TIMEOUT", "upload_mission()", 3, ())


@pytest.mark.network
def test_upload_mission__udpin_port_in_use() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))
        url = f"udpin://127.0.0.1:{busy.getsockname()[1]}"
        with pytest.raises(UploadError, match=rf"could not open {url}: BIND_ERROR: port \d+ is already in use") as info:
            _bounded(lambda: upload_mission(_mission(), url, timeout_s=1.0))
    assert info.value.result == "BIND_ERROR"


# --- ArduPilot's storage as measured: 650 rows, whole-degree gimbal angles --------------------

def _rows_mission(n_rows: int, firmware: str = "ardupilot") -> Mission:
    """A mission of exactly ``n_rows`` upload rows (ArduPilot: items + home) whose gimbal angles
    are fractional, as in a hand-edited .plan (the builder writes whole degrees)."""
    n_items = n_rows - (1 if firmware == "ardupilot" else 0)
    items = [MissionItem(command=22, frame=3, z_alt_m=10.0, label="takeoff")]
    i = 0
    while len(items) + 6 <= n_items - 1:
        lat, lon, alt = HOME.lat_deg + 1e-6 * i, HOME.lon_deg + 2e-6 * (i % 7), 8.0 + 0.0137 * i
        pitch = -1.1048 - (i * 0.37) % 88.0                 # fractional, within the gimbal range
        yaw = (103.3804 + 7.13 * i) % 360.0 - 180.0         # fractional, +-180
        items += [
            MissionItem(command=16, frame=3, x_lat_deg=lat, y_lon_deg=lon, z_alt_m=alt, label=f"pose {i} arrive"),
            MissionItem(command=1000, frame=2, param1=pitch, param2=yaw, x_lat_deg=16.0, label=f"pose {i} gimbal"),
            MissionItem(command=115, frame=2, param1=yaw % 360.0, label=f"pose {i} yaw"),
            MissionItem(command=112, frame=2, param1=2.8, label=f"pose {i} settle"),
            MissionItem(command=2000, frame=2, param3=1.0, label=f"pose {i} photo"),
            MissionItem(command=16, frame=3, param1=6.0, x_lat_deg=lat, y_lon_deg=lon, z_alt_m=alt,
                        label=f"pose {i} hold"),
        ]
        i += 1
    while len(items) < n_items - 1:
        items.append(MissionItem(command=16, frame=3, param1=1.0, x_lat_deg=HOME.lat_deg, y_lon_deg=HOME.lon_deg,
                                 z_alt_m=12.3456, label=f"pad {len(items)}"))
    items.append(MissionItem(command=21, frame=3, x_lat_deg=HOME.lat_deg, y_lon_deg=HOME.lon_deg, label="land"))
    m = Mission(home=HOME, items=tuple(items), firmware=firmware)
    assert len(to_raw_items(m)) == n_rows
    return m


@pytest.mark.network
def test_upload_mission__650_rows_fractional_angles_to_ardupilot_like_vehicle_read_back_clean() -> None:
    mission = _rows_mission(650)
    port = _free_udp_port()
    with PymavlinkVehicle(transport="udp_client", port=port, normalise_like_ardupilot=True) as vehicle:
        assert vehicle.capacity_rows == 650                 # the measured default
        report = _bounded(lambda: upload_mission(mission, f"udpin://127.0.0.1:{port}", timeout_s=5.0))
    assert report.verified and report.n_items == 650 and report.differences == ()
    stored = vehicle.stored_items()
    gimbals = [(r, s) for r, s in zip(to_raw_items(mission), stored) if r.command == 1000]
    assert len(gimbals) == 107
    # the vehicle really truncated them, and the read-back was still clean
    assert any(r.param1 != s.param1 for r, s in gimbals)
    assert all(s.param1 == float(int(np.float32(r.param1))) and s.param2 == float(int(np.float32(r.param2)))
               for r, s in gimbals)
    assert (gimbals[0][1].param1, gimbals[0][1].param2) == (-1.0, -76.0)   # -1.1048 -> -1, -76.6196 -> -76
    assert vehicle.acks_sent == [0] and vehicle.statustexts_sent == []


@pytest.mark.network
def test_upload_mission__651_rows_refused_naming_brd_sd_mission_and_the_counts() -> None:
    mission = _rows_mission(651)
    port = _free_udp_port()
    with PymavlinkVehicle(transport="udp_client", port=port, normalise_like_ardupilot=True) as vehicle:
        with pytest.raises(UploadError, match=r"has no space for this mission: it was sent 651 rows \(650 mission "
                                              r"items \+ the home row\), it holds at most 650 rows \(it said \"Only "
                                              r"650 items are supported\"\)\. On ArduPilot, set BRD_SD_MISSION") as info:
            _bounded(lambda: upload_mission(mission, f"udpin://127.0.0.1:{port}", timeout_s=5.0))
    err = info.value
    assert err.result == "MAV_MISSION_NO_SPACE" and err.seq is None and err.origin == "upload_mission()"
    assert "mission.max_items" in str(err)
    assert vehicle.acks_sent == [4] and vehicle.statustexts_sent == ["Only 650 items are supported"]
    assert vehicle.received_uploads == [] and vehicle.stored_items() == []     # refused as a whole


@pytest.mark.network
def test_upload_mission__other_capacity_named_from_the_vehicle_statustext() -> None:
    port = _free_udp_port()
    with PymavlinkVehicle(transport="udp_client", port=port, capacity_rows=12):
        with pytest.raises(UploadError, match=r"it was sent 15 rows \(14 mission items \+ the home row\), it holds "
                                              r"at most 12 rows") as info:
            _bounded(lambda: upload_mission(_mission(), f"udpin://127.0.0.1:{port}", timeout_s=5.0))
    assert "BRD_SD_MISSION" in str(info.value)


@pytest.mark.network
def test_upload_mission__650_rows_fractional_angles_to_mavsdk_server_read_back_clean() -> None:
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.mission_raw_server import MissionRawServer

    mission = _rows_mission(650)
    port = _free_udp_port()
    received: list[list[Any]] = []
    got_it = threading.Event()

    def on_mission(result: Any, plan: Any, _ud: Any) -> None:
        received.append(list(plan.mission_items))
        got_it.set()

    with Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT)) as vehicle:
        assert vehicle.add_any_connection(f"udpout://127.0.0.1:{port}") == 0
        server = MissionRawServer(vehicle.server_component())
        server.subscribe_incoming_mission(on_mission)
        report = _bounded(lambda: upload_mission(mission, f"udpin://127.0.0.1:{port}", timeout_s=5.0))
        assert got_it.wait(5.0)
    assert report.verified and report.n_items == 650
    _rows_equal_exactly(to_raw_items(mission), received[0])          # MAVSDK stores the floats as sent


@pytest.mark.network
def test_upload_mission__hand_edited_plan_with_fractional_angles_reads_back_clean(tmp_path: Path) -> None:
    import json

    from exporters import MissionConfig, build_mission
    from exporters.qgc_plan import write_plan
    from exporters.readers import read_mission_file
    from test_build import tiny_frame, tiny_plan

    path = write_plan(build_mission(tiny_plan(), tiny_frame(), MissionConfig(pointing="stop")), tmp_path / "m.plan")
    doc = json.loads(path.read_text())
    gimbals = [it for it in doc["mission"]["items"] if it["command"] == 1000]
    assert all(float(it["params"][0]).is_integer() for it in gimbals)       # the writer wrote whole degrees
    for k, it in enumerate(gimbals):                                       # ... a user edits them in QGC
        it["params"][0] += 0.4 if it["params"][0] < 0 else -0.3
        it["params"][1] += 0.855 - k * 0.1
    path.write_text(json.dumps(doc))
    mission = read_mission_file(path)
    port = _free_udp_port()
    with PymavlinkVehicle(transport="udp_client", port=port, normalise_like_ardupilot=True) as vehicle:
        report = _bounded(lambda: upload_mission(mission, f"udpin://127.0.0.1:{port}", timeout_s=5.0))
    assert report.verified
    stored = [s for s in vehicle.stored_items() if s.command == 1000]
    assert [s.param1 for s in stored] != [it["params"][0] for it in gimbals]   # truncated on the vehicle
