"""The mission protocol over the wire with pymavlink (mambo_gcs.mission, upload_mission.py)."""

from __future__ import annotations

import math
import socket
import time
from dataclasses import replace

import pytest

from conftest import mission_path
import upload_mission
from mambo_gcs import mission as um
from mambo_gcs.lossy import LossyProxy
from mambo_gcs.pymavlink_link import connect, mavlink, recv_from_target


def _assert_same(sent, got, legacy):
    diff = um.differences(sent, got, legacy)
    assert not diff, "\n".join(diff)


@pytest.mark.parametrize("legacy", [True, False], ids=["MISSION_ITEM", "MISSION_ITEM_INT"])
def test_square_uploads_and_reads_back_field_by_field(sitl, legacy):
    items = um.load_mission(mission_path("square.waypoints"))
    assert len(items) == 7 and items[0].command == 22
    requests = []
    um.upload(sitl.mav, items, legacy=legacy, timeout=10,
              progress=lambda seq, n: requests.append(seq))
    assert sorted(set(requests)) == list(range(len(items)))
    got = um.download(sitl.mav, legacy=legacy, timeout=10)
    assert len(got) == 7
    _assert_same(items, got, legacy)
    if legacy:
        # float32-exact: the latitude came back as the float32 we sent, not via 1e7 ints.
        sent = um.as_sent(items, True)
        assert all(g.x == s.x and g.y == s.y for g, s in zip(got, sent))
    else:
        assert [g.int_xy() for g in got] == [s.int_xy() for s in items]


def test_plan_file_uploads_the_same_square(sitl):
    plan = um.load_mission(mission_path("square.plan"))
    wpl = um.load_mission(mission_path("square.waypoints"))
    _assert_same(wpl, plan, False)
    um.upload(sitl.mav, plan, timeout=10)
    _assert_same(plan, um.download(sitl.mav, timeout=10), False)


def test_hundred_items_download_equal_to_the_upload(sitl):
    items = um.load_mission(mission_path("hundred.waypoints"))
    assert len(items) == 100
    um.upload(sitl.mav, items, timeout=20)
    got = um.download(sitl.mav, timeout=20)
    assert len(got) == 100
    _assert_same(items, got, False)


def _wait_upload_abandoned(mav, timeout):
    """Messages from the autopilot until it has been silent on the mission protocol for 1 s."""
    seen, last = [], time.monotonic()
    end = time.monotonic() + timeout
    while time.monotonic() < end and time.monotonic() - last < 1.0:
        m = mav.recv_match(type=["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"],
                           blocking=True, timeout=0.2)
        if m is not None:
            seen.append((time.monotonic(), m))
            last = time.monotonic()
    return seen


def test_interrupted_upload_leaves_the_previous_mission(sitl):
    mav = sitl.mav
    square = um.load_mission(mission_path("square.waypoints"))
    um.upload(mav, square, timeout=10)
    other = um.load_mission(mission_path("hundred.waypoints"))[:10]
    mav.mav.mission_count_send(mav.target_system, mav.target_component, len(other), 0)
    answered = 0
    t0 = time.monotonic()
    while answered < len(other) // 2 and time.monotonic() - t0 < 5:
        m = recv_from_target(mav, ["MISSION_REQUEST_INT", "MISSION_REQUEST"], t0 + 5, 1.0)
        assert m is not None, "no MISSION_REQUEST_INT after MISSION_COUNT"
        um.send_item(mav, other[m.seq], legacy=False)
        answered += 1
    silent_from = time.monotonic()
    seen = _wait_upload_abandoned(mav, 9.0)
    rerequests = [m for _, m in seen if m.get_type() != "MISSION_ACK"]
    assert rerequests, "the autopilot never re-requested the missing item"
    assert all(m.seq == len(other) // 2 for m in rerequests)
    # As PX4: re-requested every 250 ms until 5 s pass without progress (about 19 times).
    assert 15 <= len(rerequests) <= 21, len(rerequests)
    gave_up = (seen[-1][0] - silent_from) if seen else 0.0
    assert 4.5 < gave_up < 6.5, f"gave up {gave_up:.2f} s after the uploader went silent"
    acks = [m for _, m in seen if m.get_type() == "MISSION_ACK"]
    assert [a.type for a in acks] == [mavlink.MAV_MISSION_OPERATION_CANCELLED]
    got = um.download(mav, timeout=10)
    _assert_same(square, got, False)


BAD = [
    ("unknown command 31999", dict(command=31999), False, mavlink.MAV_MISSION_UNSUPPORTED),
    ("frame 10", dict(frame=10), False, mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
    ("NaN latitude", dict(x=float("nan")), True, mavlink.MAV_MISSION_INVALID_PARAM5_X),
]


@pytest.mark.parametrize("what,change,legacy,code", BAD, ids=[b[0] for b in BAD])
def test_bad_item_is_refused_with_its_code_and_the_mission_kept(sitl, what, change, legacy, code):
    square = um.load_mission(mission_path("square.waypoints"))
    um.upload(sitl.mav, square, timeout=10)
    bad = list(square)
    bad[2] = replace(bad[2], **change)
    with pytest.raises(um.MissionRefused) as err:
        um.upload(sitl.mav, bad, legacy=legacy, timeout=10)
    assert err.value.result == code, f"{what}: got {err.value.name}, want {um.result_name(code)}"
    _assert_same(square, um.download(sitl.mav, timeout=10), False)


def test_count_5000_is_no_space_and_the_mission_kept(sitl):
    mav = sitl.mav
    square = um.load_mission(mission_path("square.waypoints"))
    um.upload(mav, square, timeout=10)
    mav.mav.mission_count_send(mav.target_system, mav.target_component, 5000, 0)
    m = recv_from_target(mav, ["MISSION_ACK", "MISSION_REQUEST_INT", "MISSION_REQUEST"],
                         time.monotonic() + 5, 5)
    assert m is not None, "no answer to MISSION_COUNT 5000"
    assert m.get_type() == "MISSION_ACK", f"expected MISSION_ACK, got {m}"
    assert m.type == mavlink.MAV_MISSION_NO_SPACE, um.result_name(m.type)
    _assert_same(square, um.download(mav, timeout=10), False)


def test_cli_reports_the_refusal_name_and_exits_nonzero(sitl, tmp_path):
    import subprocess
    import sys
    bad = um.load_mission(mission_path("square.waypoints"))
    bad[1] = replace(bad[1], command=31999)
    path = tmp_path / "bad.waypoints"
    path.write_text(um.format_wpl(bad))
    sitl.disconnect()
    script = upload_mission.__file__
    done = subprocess.run([sys.executable, script, str(path), "--connect", sitl.gcs_url,
                           "--timeout", "10"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 1, done.stdout + done.stderr
    assert "MAV_MISSION_UNSUPPORTED" in done.stderr
    good = subprocess.run([sys.executable, script, mission_path("square.waypoints"),
                           "--connect", sitl.gcs_url, "--readback", "--legacy"],
                          capture_output=True, text=True, timeout=60)
    assert good.returncode == 0, good.stdout + good.stderr
    assert "readback: 7 items, identical" in good.stdout


def test_wpl_round_trip_and_nan_formatting():
    items = um.load_mission(mission_path("orbit.waypoints"))
    assert [i.command for i in items] == [22, 18, 21]
    assert items[1].param3 == 0.5 and items[1].param1 == 6.0
    again = um.load_wpl(um.format_wpl(items))
    _assert_same(items, again, True)
    assert math.isnan(items[0].param4)


def test_shipped_missions_are_the_generators_output():
    import make_missions
    assert make_missions.main(["--check", "--out", mission_path("")]) == 0
    for name in ("orbit.waypoints", "square.waypoints", "hundred.waypoints", "square.plan"):
        first = um.load_mission(mission_path(name))[0]
        assert first.command == 22 and first.seq == 0, f"{name}: line 0 must be NAV_TAKEOFF"


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _lossy_mission(n: int) -> list:
    square = um.load_mission(mission_path("hundred.waypoints"))
    return [replace(it, seq=k, current=int(k == 0)) for k, it in enumerate(square[:n])]


def test_upload_and_download_over_40_percent_loss_both_ways_complete_whole(sitl):
    """mambo_gcs.mission and the autopilot both re-send every 250 ms until 5 s pass without
    progress (PX4's timing): a 20-item upload and its download complete whole through a
    proxy that drops 40 % of the datagrams each way (they used to give up after 1.5 s)."""
    items = _lossy_mission(20)
    client_port = _free_udp_port()
    # The proxy takes the API link's port: the autopilot's datagrams go through it.
    with LossyProxy(vehicle_port=sitl.api_port, client_port=client_port, loss=0.4, seed=5,
                    max_seconds=120) as proxy:
        mav = connect(f"udpin:127.0.0.1:{client_port}", timeout=30)
        try:
            t0 = time.monotonic()
            um.upload(mav, items, timeout=90)
            up_s = time.monotonic() - t0
            t0 = time.monotonic()
            got = um.download(mav, timeout=90)
            down_s = time.monotonic() - t0
        finally:
            mav.close()
    stats = proxy.stats()
    print(f"\n40 % loss: 20-item upload {up_s:.1f} s, download {down_s:.1f} s; {stats}")
    _assert_same(items, got, False)
    # The loss was real, both ways.
    for way in ("to_client", "to_vehicle"):
        assert stats[way]["dropped"] > 0
    # And what is stored (read over the clean GCS link) is the same.
    _assert_same(items, um.download(sitl.mav, timeout=30), False)
