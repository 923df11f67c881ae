"""``missionplan upload DIR --connect URL`` end to end: the console script in a subprocess against
real MAVLink peers in this process (tests/exporters/pymavlink_vehicle.py), on a folder planned
by the console script itself (the tiny two-box site of tests/e2e_util.py).

Checks the two upload promises at the command line: a stock-ArduPilot-like vehicle (whole-degree
gimbal storage, 650-row limit) ends "identical"; a failed upload prints exactly one ``error:`` line,
with MAVSDK's own log lines only under ``-v``.
"""

from __future__ import annotations

import json
import socket
from pathlib import Path

import pytest

from e2e_util import FAST_PLAN_SETS, describe, run_cli, tiny_site
from pymavlink_vehicle import PymavlinkVehicle

pytestmark = pytest.mark.network


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder planned by the CLI on the tiny site (cwd of the upload commands; the plan is in ./out)."""
    d = tmp_path_factory.mktemp("cli_upload")
    tiny_site(d)
    proc = run_cli(["plan", "site.toml", "--out", "out", "-q", "--no-report", *FAST_PLAN_SETS], cwd=d)
    assert proc.returncode == 0, describe(proc)
    return d


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _lines(text: str) -> list[str]:
    return [ln for ln in text.replace("\r", "\n").splitlines() if ln.strip()]


def _upload(planned: Path, url: str, *extra: str, vehicle_kw: dict | None = None):  # type: ignore[no-untyped-def]
    if vehicle_kw is None:
        return run_cli(["upload", "out", "--connect", url, "--timeout", "3", *extra], cwd=planned, timeout_s=120), None
    port = int(url.rsplit(":", 1)[1])
    with PymavlinkVehicle(transport="udp_client", port=port, **vehicle_kw) as vehicle:
        proc = run_cli(["upload", "out", "--connect", url, "--timeout", "5", *extra], cwd=planned, timeout_s=120)
    return proc, vehicle


def _assert_one_error_line(proc, *needles: str) -> str:  # type: ignore[no-untyped-def]
    info = describe(proc)
    assert proc.returncode == 2, info
    lines = _lines(proc.stderr)      # nothing else: no MAVSDK line, no warning
    assert len(lines) == 1 and lines[0].startswith("error: upload failed: "), info
    for needle in needles:
        assert needle in lines[0], info
    assert "Traceback" not in proc.stderr and proc.stdout.strip() == "", info
    return lines[0]


def test_cli_upload__ardupilot_like_vehicle_reads_back_identical(planned: Path) -> None:
    port = _free_udp_port()
    proc, vehicle = _upload(planned, f"udpin://127.0.0.1:{port}", vehicle_kw={"normalise_like_ardupilot": True})
    assert proc.returncode == 0, describe(proc)
    assert "read back and compared: identical" in proc.stdout, describe(proc)
    assert _lines(proc.stderr) == [], describe(proc)
    sent = vehicle.received_uploads[0]
    assert 10 < len(sent) <= 650
    gimbals = [i for i in sent if i.command == 1000]
    rois = [i for i in sent if i.command == 195]             # the default pointing = 'approach': an ROI a pose ...
    plan = json.loads((planned / "out" / "plan.json").read_text())
    assert len(gimbals) + len(rois) == len(plan["poses"]) > 0 and rois   # ... or the gimbal item when near vertical
    steep = [p for p in plan["poses"] if abs(p["pitch_deg"]) > 85.0]
    assert len(gimbals) == len(steep)
    plan["poses"] = steep
    # plan.json holds the angles that fly (whole degrees on ArduPilot), and the mission writes exactly those
    assert all(float(g.param1).is_integer() and float(g.param2).is_integer() for g in gimbals)
    assert [g.param1 for g in gimbals] == [p["pitch_deg"] for p in plan["poses"]]
    assert [g.param2 % 360.0 for g in gimbals] == [p["yaw_north_deg"] for p in plan["poses"]]
    yaws = [i.param1 for i in sent if i.command == 115]
    assert yaws == [g.param2 % 360.0 for g in gimbals]           # the vehicle heading agrees with the gimbal yaw


def test_cli_upload__over_the_vehicles_capacity_names_brd_sd_mission(planned: Path) -> None:
    port = _free_udp_port()
    proc, vehicle = _upload(planned, f"udpin://127.0.0.1:{port}", vehicle_kw={"normalise_like_ardupilot": True,
                                                                               "capacity_rows": 20})
    line = _assert_one_error_line(proc, "has no space for this mission", "it holds at most 20 rows",
                                  "BRD_SD_MISSION", "mission.max_items")
    assert vehicle.statustexts_sent == ["Only 20 items are supported"] and vehicle.acks_sent == [4]
    assert "rows (" in line and "mission items + the home row" in line


@pytest.mark.parametrize("kind", ["rejected item", "stalled mid-upload", "dead tcp port", "dead udp port"])
def test_cli_upload__failure_is_one_error_line_mavsdk_lines_only_with_verbose(planned: Path, kind: str) -> None:
    if kind == "rejected item":
        url, kw = f"udpin://127.0.0.1:{_free_udp_port()}", {"reject_seq": 5}
        needle = "rejected seq 5"
    elif kind == "stalled mid-upload":
        url, kw = f"udpin://127.0.0.1:{_free_udp_port()}", {"stall_at_seq": 5}
        needle = "timed out after the vehicle asked for seq 5"
    elif kind == "dead tcp port":
        url, kw, needle = f"tcpout://127.0.0.1:{_free_tcp_port()}", None, "no autopilot heard"
    else:
        url, kw, needle = f"udpin://127.0.0.1:{_free_udp_port()}", None, "no autopilot heard"
    quiet, _ = _upload(planned, url, vehicle_kw=kw)
    _assert_one_error_line(quiet, needle)
    if kind == "dead udp port":
        return   # MAVSDK says nothing there but its version line; the verbose case is the same as tcp
    verbose, _ = _upload(planned, url, "-v", vehicle_kw=kw)
    assert verbose.returncode == 2, describe(verbose)
    mavsdk = [ln for ln in _lines(verbose.stderr) if "exporters.mavsdk_upload.mavsdk: MAVSDK " in ln]
    assert any("MAVSDK info: MAVSDK version" in ln for ln in mavsdk), describe(verbose)
    if kind == "dead tcp port":      # MAVSDK retries the connection about once a second
        assert sum("Connect error" in ln for ln in mavsdk) >= 2, describe(verbose)
    if kind == "stalled mid-upload":
        assert any("MAVSDK warn: " in ln for ln in mavsdk), describe(verbose)
    errors = [ln for ln in _lines(verbose.stderr) if ln.startswith("error:")]
    assert len(errors) == 1 and needle in errors[0], describe(verbose)


@pytest.mark.slow
def test_cli_upload__every_sortie_of_the_builtin_bridge_fits_a_stock_ardupilot(tmp_path: Path) -> None:
    """Issue 10 acceptance: the built-in bridge with default settings, every sortie <= 650 rows, each uploads
    to the ArduPilot-like vehicle (whole-degree gimbal storage, 650-row limit) and reads back identical."""
    proc = run_cli(["plan", "--out", "out", "-q", "--no-report"], cwd=tmp_path, timeout_s=900)
    assert proc.returncode == 0, describe(proc)
    plan = json.loads((tmp_path / "out" / "plan.json").read_text())
    n = len(plan["sorties"])
    # issue 15 acceptance: one battery (15 min usable at the default 20 min and 25 % reserve) since the flight-time
    # objective; three sorties before it
    assert n == 1 and plan["summary"]["estimated_flight_time_s"] <= 900.0
    for k in range(1, n + 1):
        wpl = (tmp_path / "out" / f"mission_sortie{k}of{n}.waypoints").read_text().splitlines()
        assert len(wpl) - 1 <= 650                   # rows after the header, home included
        port = _free_udp_port()
        with PymavlinkVehicle(transport="udp_client", port=port, normalise_like_ardupilot=True) as vehicle:
            up = run_cli(["upload", "out", "--sortie", str(k), "--connect", f"udpin://127.0.0.1:{port}",
                          "--timeout", "5"], cwd=tmp_path, timeout_s=300)
        assert up.returncode == 0 and "identical" in up.stdout, describe(up)
        assert len(vehicle.received_uploads[0]) == len(wpl) - 1
