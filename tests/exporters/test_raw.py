"""exporters.raw: neutral mission <-> MISSION_ITEM_INT rows, read-back comparison."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from exporters.mission import HomePosition, Mission, MissionItem
from exporters.raw import (
    Difference,
    RawItem,
    RawMissionError,
    compare_missions,
    from_raw_items,
    to_raw_items,
)

HOME = HomePosition(lat_deg=-35.3632621, lon_deg=149.1652374, alt_amsl_m=584.09)


def _mission(firmware: str = "ardupilot") -> Mission:
    items = (
        MissionItem(command=22, frame=3, param4=math.nan, z_alt_m=10.0, label="takeoff"),
        MissionItem(command=16, frame=3, param1=2.0, param4=math.nan,
                    x_lat_deg=-35.36320, y_lon_deg=149.16530, z_alt_m=12.5, label="viewpoint 0"),
        MissionItem(command=1000, frame=2, param1=-30.0, param2=45.0, x_lat_deg=16.0, label="gimbal 0"),
        MissionItem(command=2000, frame=2, param3=1.0, z_alt_m=math.nan, label="photo 0"),
        MissionItem(command=115, frame=2, param1=270.0, param2=20.0, label="yaw"),
        MissionItem(command=21, frame=3, x_lat_deg=HOME.lat_deg, y_lon_deg=HOME.lon_deg, label="land"),
    )
    return Mission(home=HOME, items=items, firmware=firmware)


def _with(rows: list[RawItem], seq: int, **changes: float | int) -> list[RawItem]:
    out = list(rows)
    out[seq] = replace(out[seq], **changes)
    return out


# --- to_raw_items ---------------------------------------------------------------------------

def test_to_raw_items__ardupilot_home_row_first_and_seq_shifted() -> None:
    rows = to_raw_items(_mission("ardupilot"))
    assert len(rows) == 7
    assert [r.seq for r in rows] == list(range(7))
    home = rows[0]
    assert (home.frame, home.command, home.current, home.autocontinue) == (0, 16, 1, 1)
    assert (home.x, home.y, home.z) == (-353632621, 1491652374, 584.09)
    assert (home.param1, home.param2, home.param3, home.param4) == (0.0, 0.0, 0.0, 0.0)
    assert rows[1].command == 22 and rows[2].command == 16
    assert [r.current for r in rows] == [1, 0, 0, 0, 0, 0, 0]
    assert all(r.mission_type == 0 for r in rows)


def test_to_raw_items__px4_has_no_home_row() -> None:
    rows = to_raw_items(_mission("px4"))
    assert len(rows) == 6
    assert rows[0].command == 22 and rows[0].seq == 0 and rows[0].current == 1
    assert [r.current for r in rows[1:]] == [0] * 5


def test_to_raw_items__latlon_scaled_and_rounded_to_int32() -> None:
    m = Mission(home=HOME, firmware="px4", items=(
        MissionItem(command=16, frame=3, x_lat_deg=47.12345678, y_lon_deg=-8.00000004, z_alt_m=1.0),
        MissionItem(command=16, frame=0, x_lat_deg=-0.00000006, y_lon_deg=179.99999996, z_alt_m=500.0),
    ))
    rows = to_raw_items(m)
    assert (rows[0].x, rows[0].y) == (471234568, -80000000)
    assert (rows[1].x, rows[1].y) == (-1, 1800000000)
    assert isinstance(rows[0].x, int) and isinstance(rows[0].y, int)


def test_to_raw_items__frame2_params56_kept_as_ints() -> None:
    rows = to_raw_items(_mission("px4"))
    gimbal = rows[2]
    assert (gimbal.frame, gimbal.command, gimbal.x, gimbal.y) == (2, 1000, 16, 0)
    assert isinstance(gimbal.x, int)
    assert (gimbal.param1, gimbal.param2) == (-30.0, 45.0)


def test_to_raw_items__nan_params_pass_through() -> None:
    rows = to_raw_items(_mission("px4"))
    assert math.isnan(rows[0].param4)   # takeoff yaw unset
    assert math.isnan(rows[3].z)        # IMAGE_START_CAPTURE p7 reserved


@pytest.mark.parametrize("value", [16.5, math.nan, math.inf])
def test_to_raw_items__frame2_non_integral_param5_refused(value: float) -> None:
    m = Mission(home=HOME, firmware="px4",
                items=(MissionItem(command=1000, frame=2, x_lat_deg=value, label="gimbal 7"),))
    with pytest.raises(RawMissionError, match=r"seq 0 \(command 1000, frame 2\) \('gimbal 7'\).*param5.*not an integer"):
        to_raw_items(m)


def test_to_raw_items__frame2_param6_out_of_int32_refused() -> None:
    m = Mission(home=HOME, firmware="px4", items=(MissionItem(command=1000, frame=2, y_lon_deg=2.0**31),))
    with pytest.raises(RawMissionError, match="param6.*int32"):
        to_raw_items(m)


@pytest.mark.parametrize(("lat", "lon", "match"), [
    (math.nan, 8.0, "x_lat_deg = nan is not a finite number"),
    (91.0, 8.0, r"x_lat_deg = 91.0 deg is outside \[-90, 90\]"),
    (47.0, -180.5, r"y_lon_deg = -180.5 deg is outside \[-180, 180\]"),
])
def test_to_raw_items__bad_position_refused(lat: float, lon: float, match: str) -> None:
    m = Mission(home=HOME, firmware="ardupilot",
                items=(MissionItem(command=16, frame=3, x_lat_deg=lat, y_lon_deg=lon),))
    with pytest.raises(RawMissionError, match=match):
        to_raw_items(m)


def test_to_raw_items__bad_home_refused() -> None:
    m = Mission(home=HomePosition(lat_deg=math.nan, lon_deg=8.0, alt_amsl_m=400.0), firmware="ardupilot")
    with pytest.raises(RawMissionError, match="home position: lat_deg = nan"):
        to_raw_items(m)


def test_to_raw_items__unsupported_frame_refused() -> None:
    m = Mission(home=HOME, firmware="px4", items=(MissionItem(command=16, frame=1),))
    with pytest.raises(RawMissionError, match="frame 1 is not supported"):
        to_raw_items(m)


def test_to_raw_items__unknown_firmware_refused() -> None:
    with pytest.raises(RawMissionError, match=r"firmware must be one of \('ardupilot', 'px4'\), got 'inav'"):
        to_raw_items(replace(_mission(), firmware="inav"))


def test_to_raw_items__empty_mission() -> None:
    assert [r.command for r in to_raw_items(Mission(home=HOME, firmware="ardupilot"))] == [16]
    assert to_raw_items(Mission(home=HOME, firmware="px4")) == []


# --- from_raw_items -------------------------------------------------------------------------

@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_from_raw_items__inverts_to_raw_items(firmware: str) -> None:
    m = _mission(firmware)
    back = from_raw_items(to_raw_items(m), firmware, None if firmware == "ardupilot" else HOME)
    assert back.firmware == firmware
    assert len(back) == len(m)
    for a, b in zip(m, back):
        assert a.same_as(b), (a, b)
    assert back.home.lat_deg == pytest.approx(HOME.lat_deg, abs=1e-7)
    assert back.home.alt_amsl_m == HOME.alt_amsl_m


def test_from_raw_items__explicit_home_wins_over_row0() -> None:
    other = HomePosition(lat_deg=1.0, lon_deg=2.0, alt_amsl_m=3.0)
    assert from_raw_items(to_raw_items(_mission()), "ardupilot", other).home == other


def test_from_raw_items__px4_needs_home() -> None:
    with pytest.raises(RawMissionError, match="PX4 mission has no home row"):
        from_raw_items(to_raw_items(_mission("px4")), "px4")


def test_from_raw_items__seq_out_of_order_refused() -> None:
    rows = to_raw_items(_mission())
    rows[2], rows[3] = rows[3], rows[2]
    with pytest.raises(RawMissionError, match="row 2 has seq 3"):
        from_raw_items(rows, "ardupilot")


def test_from_raw_items__ardupilot_without_rows_refused() -> None:
    with pytest.raises(RawMissionError, match="needs row 0"):
        from_raw_items([], "ardupilot")


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(-90, 90), st.floats(-180, 180), st.floats(-100, 1000, width=32),
                          st.sampled_from([0, 3, 10]), st.integers(-(2**31), 2**31 - 1)),
                min_size=0, max_size=12),
       st.sampled_from(["ardupilot", "px4"]))
def test_from_raw_items__random_round_trip(points: list[tuple[float, float, float, int, int]], firmware: str) -> None:
    items = []
    for lat, lon, alt, frame, flag in points:
        items.append(MissionItem(command=16, frame=frame, x_lat_deg=lat, y_lon_deg=lon, z_alt_m=alt))
        items.append(MissionItem(command=1000, frame=2, x_lat_deg=float(flag), param1=-10.0))
    m = Mission(home=HOME, items=tuple(items), firmware=firmware)
    rows = to_raw_items(m)
    back = from_raw_items(rows, firmware, HOME)
    assert all(a.same_as(b) for a, b in zip(m, back)) and len(back) == len(m)
    assert compare_missions(rows, to_raw_items(back), firmware) == []


# --- compare_missions -----------------------------------------------------------------------

def test_compare_missions__identical_is_empty_and_nan_equals_nan() -> None:
    rows = to_raw_items(_mission())
    assert any(math.isnan(r.param4) for r in rows)
    assert compare_missions(rows, list(rows), "ardupilot") == []


def test_compare_missions__float32_wire_rounding_is_not_a_difference() -> None:
    rows = _with(to_raw_items(_mission("px4")), 1, z=12.3, param1=0.1)
    wire = [replace(r, param1=float(np.float32(r.param1)), z=float(np.float32(r.z))) for r in rows]
    assert wire[1].z != 12.3  # the float32 value really differs from the float64 one
    assert compare_missions(rows, wire, "px4") == []
    next_f32 = float(np.nextafter(np.float32(12.3), np.float32(13.0)))
    assert compare_missions(rows, _with(wire, 1, z=next_f32), "px4") == [
        Difference(seq=1, field="z", sent=12.3, got=next_f32)]


def test_compare_missions__changed_field_reported() -> None:
    rows = to_raw_items(_mission())
    got = _with(rows, 2, param1=7.0)
    assert compare_missions(rows, got, "ardupilot") == [Difference(seq=2, field="param1", sent=2.0, got=7.0)]


def test_compare_missions__nan_against_number_reported() -> None:
    rows = to_raw_items(_mission())
    got = _with(rows, 1, param4=0.0)
    diffs = compare_missions(rows, got, "ardupilot")
    assert [(d.seq, d.field, d.got) for d in diffs] == [(1, "param4", 0.0)]
    assert math.isnan(diffs[0].sent)


def test_compare_missions__int_fields_exact() -> None:
    rows = to_raw_items(_mission())
    got = _with(_with(rows, 2, x=rows[2].x + 1), 3, command=1001)
    assert [(d.seq, d.field) for d in compare_missions(rows, got, "ardupilot")] == [(2, "x"), (3, "command")]


def test_compare_missions__current_flag_not_compared() -> None:
    rows = to_raw_items(_mission())
    assert compare_missions(rows, _with(_with(rows, 0, current=0), 4, current=1), "ardupilot") == []


def test_compare_missions__count_mismatch_reported() -> None:
    rows = to_raw_items(_mission())
    diffs = compare_missions(rows, rows[:-2], "ardupilot")
    assert diffs == [Difference(seq=-1, field="count", sent=7, got=5)]
    assert str(diffs[0]) == "item count: sent 7, vehicle has 5"


def _ardupilot_readback(rows: list[RawItem]) -> list[RawItem]:
    """What ArduPilot Copter returns for these rows (ardupilot_sitl.md §3.10)."""
    out = [RawItem(seq=0, frame=0, command=16, current=0, autocontinue=1, param1=0.0, param2=0.0,
                   param3=0.0, param4=0.0, x=-353632000, y=1491652000, z=583.0)]
    for r in rows[1:]:
        if r.frame in (0, 3, 10):  # AP_Mission stores int32(z * 100.0f) centimetres
            r = replace(r, z=float(np.float32(int(np.float32(r.z) * np.float32(100.0))) * np.float32(0.01)))
        r = replace(r, frame=0 if r.frame == 2 else r.frame)
        if r.command == 16:
            r = replace(r, param2=0.0, param3=0.0, param4=0.0)
        if r.command == 21:
            r = replace(r, param4=1.0)
        out.append(r)
    return out


def test_compare_missions__ardupilot_normalisation_accepted_when_expected() -> None:
    rows = to_raw_items(_mission())
    got = _ardupilot_readback(rows)
    assert compare_missions(rows, got, "ardupilot", expect_ardupilot_normalisation=True) == []


def test_compare_missions__ardupilot_normalisation_reported_when_not_expected() -> None:
    rows = to_raw_items(_mission())
    diffs = compare_missions(rows, _ardupilot_readback(rows), "ardupilot")
    got = {(d.seq, d.field) for d in diffs}
    assert {(0, "x"), (0, "y"), (0, "z"), (3, "frame"), (4, "frame"), (5, "frame"), (2, "param4")} <= got


def test_compare_missions__normalisation_still_catches_real_changes() -> None:
    rows = to_raw_items(_mission())
    got = _ardupilot_readback(rows)
    got = _with(got, 2, frame=0)             # a location item changing frame is not normal
    got = _with(got, 3, param1=-45.0)        # a gimbal pitch changing is not normal
    diffs = compare_missions(rows, got, "ardupilot", expect_ardupilot_normalisation=True)
    assert [(d.seq, d.field) for d in diffs] == [(2, "frame"), (3, "param1")]


def test_compare_missions__normalisation_ignored_for_px4() -> None:
    rows = to_raw_items(_mission("px4"))
    got = _with(rows, 2, frame=0)
    diffs = compare_missions(rows, got, "px4", expect_ardupilot_normalisation=True)
    assert diffs == [Difference(seq=2, field="frame", sent=2, got=0)]


def test_compare_missions__mount_control_p7_normalised() -> None:
    m = Mission(home=HOME, items=(MissionItem(command=205, frame=2, param1=-45.0, z_alt_m=0.0),))
    rows = to_raw_items(m)
    got = _with(_with(rows, 1, z=2.0), 1, frame=0)
    assert compare_missions(rows, got, "ardupilot", expect_ardupilot_normalisation=True) == []
    assert len(compare_missions(rows, got, "ardupilot")) == 2


def test_compare_missions__ardupilot_altitude_centimetres() -> None:
    m = Mission(home=HOME, items=(MissionItem(command=16, frame=3, x_lat_deg=-35.0, y_lon_deg=149.0, z_alt_m=12.349),
                                  MissionItem(command=178, frame=2, param2=1.239)))
    rows = to_raw_items(m)
    got = _ardupilot_readback(rows)
    assert got[1].z == pytest.approx(12.34, abs=1e-6)
    assert compare_missions(rows, got, "ardupilot", expect_ardupilot_normalisation=True) == []
    assert [(d.seq, d.field) for d in compare_missions(rows, got, "ardupilot")
            if d.seq == 1] == [(1, "z")]
    # more than a centimetre is a real change; non-positional params are not truncated
    worse = _with(_with(got, 1, z=12.33), 2, param2=1.23)
    diffs = compare_missions(rows, worse, "ardupilot", expect_ardupilot_normalisation=True)
    assert [(d.seq, d.field) for d in diffs] == [(1, "z"), (2, "param2")]


def test_raw_mission_error__is_an_export_error() -> None:
    from exporters.errors import ExportError

    assert issubclass(RawMissionError, ExportError) and issubclass(RawMissionError, ValueError)


# --- positions as stored, the rounding margin ------------------------------------------------

def test_latlon_to_e7__is_what_to_raw_items_sends() -> None:
    from exporters.raw import latlon_to_e7, stored_position

    lats = np.array([47.12345678, -0.00000006, 40.07173849499999, 89.99999996])
    np.testing.assert_array_equal(latlon_to_e7(lats), [471234568, -1, 400717385, 900000000])
    m = Mission(home=HOME, firmware="px4", items=tuple(
        MissionItem(command=16, frame=3, x_lat_deg=float(a), y_lon_deg=149.0, z_alt_m=1.0) for a in lats))
    assert [r.x for r in to_raw_items(m)] == latlon_to_e7(lats).tolist()
    lat, lon, alt = stored_position(lats, np.full(4, -8.00000004), np.full(4, 12.349), "ardupilot")
    np.testing.assert_array_equal(lat, latlon_to_e7(lats) / 1e7)
    np.testing.assert_array_equal(lon, np.full(4, -8.0))
    np.testing.assert_array_equal(alt, np.full(4, 12.34))


@pytest.mark.parametrize(("z", "ardupilot", "px4"), [
    (12.349, 12.34, float(np.float32(12.349))),          # truncated, not rounded, to whole cm
    (2.999996, 2.99, float(np.float32(2.999996))),       # a plan point 4 um under 3 m loses almost 1 cm
    (-0.005, 0.0, float(np.float32(-0.005))),            # toward zero for negative altitudes
    (584.09, 584.09, float(np.float32(584.09))),
])
def test_stored_altitude__ardupilot_truncates_to_cm_px4_float32(z: float, ardupilot: float, px4: float) -> None:
    from exporters.raw import stored_altitude_m

    assert float(stored_altitude_m(z, "ardupilot")) == pytest.approx(ardupilot, abs=1e-9)
    assert float(stored_altitude_m(z, "px4")) == px4
    assert math.isnan(float(stored_altitude_m(math.nan, "ardupilot")))


def test_rounding_margin__bounds_the_storage_displacement_measured_with_pyproj() -> None:
    """Random positions on the whole globe: the geodesic (pyproj) + vertical distance between the
    planned and the stored position stays within 1.3 cm (our rounding) < ROUNDING_MARGIN_M; a
    ground station that truncates the 8-decimal .waypoints values to 1e-7 deg stays within 1.95 cm."""
    from pyproj import Geod

    from exporters.raw import ROUNDING_MARGIN_M, stored_position

    rng = np.random.default_rng(11)
    n = 20000
    lat = rng.uniform(-89.9, 89.9, n)
    lon = rng.uniform(-180, 180, n)
    alt = rng.uniform(0, 1000, n)
    geod = Geod(ellps="WGS84")
    slat, slon, salt = stored_position(lat, lon, alt, "ardupilot")
    _, _, horiz = geod.inv(lon, lat, slon, slat)
    ours = np.hypot(horiz, alt - salt)
    assert ours.max() < 0.0130 and ours.max() > 0.009          # the bound is tight, not vacuous
    tlat = np.trunc(np.round(lat, 8) * 1e7) / 1e7               # Mission Planner / QGC style: (int)(x * 1e7)
    tlon = np.trunc(np.round(lon, 8) * 1e7) / 1e7
    _, _, horiz_t = geod.inv(lon, lat, tlon, tlat)
    theirs = np.hypot(horiz_t, alt - salt)
    assert theirs.max() < 0.0195
    assert ROUNDING_MARGIN_M >= 0.0195


def test_ardupilot_normalised_row__matches_the_emulated_vehicle() -> None:
    """The normalisations compare_missions accepts are exactly what the independent pymavlink
    vehicle (tests/support/pymavlink_vehicle.py, written from the SITL measurements) stores."""
    from pymavlink_vehicle import PymavlinkVehicle, StoredItem

    from exporters.raw import ardupilot_normalised_row

    items = (
        MissionItem(command=22, frame=3, param4=math.nan, z_alt_m=10.004, label="takeoff"),
        MissionItem(command=16, frame=3, param1=2.0, param4=math.nan,
                    x_lat_deg=-35.36320, y_lon_deg=149.16530, z_alt_m=12.5, label="viewpoint 0"),
        MissionItem(command=1000, frame=2, param1=-1.1048, param2=103.3804, param3=5.7, param4=-2.2,
                    x_lat_deg=16.0, label="gimbal 0"),
        MissionItem(command=1000, frame=2, param1=-0.855, param2=-0.855, x_lat_deg=16.0, label="gimbal 1"),
        MissionItem(command=115, frame=2, param1=270.5, label="yaw"),
        MissionItem(command=112, frame=2, param1=2.7, label="settle"),
        MissionItem(command=205, frame=2, param1=-45.5, z_alt_m=0.0, label="mount"),
        MissionItem(command=21, frame=3, x_lat_deg=HOME.lat_deg, y_lon_deg=HOME.lon_deg, z_alt_m=-0.005,
                    label="land"),
    )
    rows = to_raw_items(Mission(home=HOME, items=items, firmware="ardupilot"))
    vehicle = PymavlinkVehicle(transport="udp_server", normalise_like_ardupilot=True)
    try:
        emulated = [vehicle.stored_like_ardupilot(StoredItem(**{f: getattr(r, f) for f in
                                                     ("seq", "frame", "command", "current", "autocontinue",
                                                      "param1", "param2", "param3", "param4", "x", "y", "z",
                                                      "mission_type")})) for r in rows]
    finally:
        vehicle.stop()
    ours = [ardupilot_normalised_row(r) for r in rows]
    for o, e in zip(ours[1:], emulated[1:]):
        for name in ("frame", "command", "param1", "param2", "param3", "param4", "x", "y"):
            a, b = getattr(o, name), getattr(e, name)
            assert (math.isnan(a) and math.isnan(b)) or a == b, (o.seq, name, a, b)
        assert o.z == pytest.approx(e.z, abs=1e-6), o.seq
    assert (ours[3].param1, ours[3].param2, ours[3].param3, ours[3].param4) == (-1.0, 103.0, 5.0, -2.0)
    assert (ours[4].param1, ours[4].param2) == (0.0, 0.0)                 # -0.855 -> 0 (toward zero)
    assert ours[5].param1 == 270.5 and ours[6].param1 == 2.7              # float fields are kept
    assert compare_missions(rows, emulated, "ardupilot", expect_ardupilot_normalisation=True) == []


def test_compare_missions__fractional_gimbal_angles_truncated_accepted_anything_else_reported() -> None:
    m = Mission(home=HOME, items=(
        MissionItem(command=1000, frame=2, param1=-1.1048, param2=103.3804, x_lat_deg=16.0),
        MissionItem(command=16, frame=3, param1=2.5, x_lat_deg=-35.0, y_lon_deg=149.0, z_alt_m=12.345),
    ))
    rows = to_raw_items(m)
    truncated = _with(_with(_with(rows, 1, param1=-1.0, param2=103.0, frame=0), 2, z=12.34), 2, param1=2.0)
    diffs = compare_missions(rows, truncated, "ardupilot", expect_ardupilot_normalisation=True)
    assert [(d.seq, d.field) for d in diffs] == [(2, "param1")]          # a shortened hold is reported
    assert [(d.seq, d.field) for d in compare_missions(rows, truncated, "ardupilot")] == [
        (1, "frame"), (1, "param1"), (1, "param2"), (2, "param1"), (2, "z")]
    rounded = _with(rows, 1, param1=-2.0, frame=0)                      # away from zero: not ArduPilot
    assert [(d.seq, d.field) for d in compare_missions(rows, rounded, "ardupilot",
                                                       expect_ardupilot_normalisation=True)] == [(1, "param1")]
    half_cm = _with(rows, 2, z=12.337)                                  # within 1 cm, not a whole cm
    assert [(d.seq, d.field) for d in compare_missions(rows, _with(half_cm, 2, param1=2.5), "ardupilot",
                                                       expect_ardupilot_normalisation=True)] == [(2, "z")]
