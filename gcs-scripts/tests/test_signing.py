"""MAVLink 2 signing on the autopilot's links, with pymavlink's own signing (2.4.50).

`sitl up --signing-key FILE` with a passphrase file: the key is SHA-256 of the passphrase,
as MAVProxy's `signing setup PASSPHRASE` derives it. A client signed with that key is
served and its replies verify; an unsigned client and a client with another key hear the
heartbeats but get no answer and change nothing; a captured signed frame sent again, and a
new stream more than a minute old, are refused. Every wait is bounded.
"""

from __future__ import annotations

import hashlib
import os
import re
import socket
import struct
import subprocess
import sys
import time

import pytest

from conftest import ROOT, Sitl, api_ports, mission_path, sitl_bin
import upload_mission as um

mavlink = um.mavlink

PASSPHRASE = "mambo sitl signing test"
KEY = hashlib.sha256(PASSPHRASE.encode("ascii")).digest()
WRONG_KEY = hashlib.sha256(b"some other passphrase").digest()
REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
# Signing timestamps: 10 us units since 2015-01-01 (pymavlink's setup_signing default).
EPOCH_2015 = 1420070400
LOG_FILTER = "warn,autopilot::link::gcs=debug"
# A parameter no test changes, read (signed) to show that earlier frames were handled.
MARKER_PARAM = "NAV_DLL_ACT"


def _write_key(tmp_path, mode=0o600) -> str:
    path = os.path.join(str(tmp_path), "gcs.key")
    with open(path, "w", encoding="ascii") as fh:
        fh.write(PASSPHRASE + "\n")
    os.chmod(path, mode)
    return path


def _run_signed(tmp_path, speed):
    """`sitl up --signing-key` at `speed` (gcs/api links at debug log level), heartbeat seen
    by a pymavlink link that has no key yet; checks the log for key material afterwards."""
    env = dict(os.environ, RUST_LOG=LOG_FILTER)
    s = Sitl(tmp_path, speed=speed, extra_args=["--signing-key", _write_key(tmp_path)], env=env)
    try:
        s.connect()
        yield s
    finally:
        rc = s.stop()
    assert rc == 0, f"sitl up exited {rc} after SIGINT:\n{s.log()}"
    with open(s.log_path, encoding="utf-8", errors="replace") as fh:
        log = fh.read()
    assert "MAVLink 2 signing on" in log, log
    assert PASSPHRASE not in log and KEY.hex() not in log.lower(), "key material in the log"
    assert "readable by other users" not in log, log


@pytest.fixture
def signed_sitl(tmp_path):
    """A signed sitl at speed max."""
    yield from _run_signed(tmp_path, "max")


@pytest.fixture
def signed_sitl_1x(tmp_path):
    """A signed sitl at 1x: simulated seconds are wall seconds, so wall-clock heartbeats
    test a simulated-time timeout."""
    yield from _run_signed(tmp_path, "1")


def _final_counts(sitl) -> dict:
    """Stop `sitl` and read the autopilot's closing count of received frames."""
    assert sitl.stop() == 0
    with open(sitl.log_path, encoding="utf-8", errors="replace") as fh:
        log = re.sub(r"\x1b\[[0-9;]*m", "", fh.read())
    line = [ln for ln in log.splitlines() if "signing: frames received" in ln]
    assert line, log
    return {k: int(v) for k, v in re.findall(r"(\w+)=(\d+)", line[-1])}


def _sign(mav, key, link_id, **kw):
    mav.setup_signing(key, sign_outgoing=True, link_id=link_id, **kw)


def _messages(mav, seconds):
    """Every message from the vehicle for `seconds` (BAD_DATA included)."""
    end = time.monotonic() + seconds
    out = []
    while (left := end - time.monotonic()) > 0:
        m = mav.recv_match(blocking=True, timeout=min(left, 0.2))
        if m is not None and (m.get_type() == "BAD_DATA" or m.get_srcSystem() == mav.target_system):
            out.append(m)
    return out


def _wait(mav, kind, pred=lambda m: True, timeout=5.0):
    end = time.monotonic() + timeout
    while (left := end - time.monotonic()) > 0:
        m = mav.recv_match(type=kind, blocking=True, timeout=min(left, 0.5))
        if m is not None and m.get_srcSystem() == mav.target_system and pred(m):
            return m
    return None


def _until(mav, kind, pred, timeout=5.0):
    """Every message from the vehicle up to and including the first `kind` that satisfies
    `pred`: the vehicle handles one link's datagrams in order, so once the answer to a later
    request is here, whatever it would have said to the earlier ones is here too. Fails after
    `timeout` s of wall time without that answer (a deadline, not a measurement)."""
    end = time.monotonic() + timeout
    out = []
    while (left := end - time.monotonic()) > 0:
        m = mav.recv_match(blocking=True, timeout=min(left, 0.2))
        if m is None or (m.get_type() != "BAD_DATA" and m.get_srcSystem() != mav.target_system):
            continue
        out.append(m)
        if m.get_type() == kind and pred(m):
            return out
    pytest.fail(f"no {kind} answer within {timeout} s; seen {[m.get_type() for m in out]}")


def _after_marker(mav):
    """Everything the vehicle sent before it answered a signed read of MARKER_PARAM (sent
    now, with the key on link id 2): the answers to every frame sent before it, if any."""
    _sign(mav, KEY, link_id=2)
    mav.mav.param_request_read_send(mav.target_system, 1, MARKER_PARAM.encode(), -1)
    seen = _until(mav, "PARAM_VALUE", lambda m: m.param_id == MARKER_PARAM)
    return seen[:-1]


def _param_set(mav, name, value):
    """Send a PARAM_SET; return the datagram as sent (signed if signing is set up)."""
    msg = mav.mav.param_set_encode(mav.target_system, 1, name.encode(), value, REAL32)
    mav.mav.send(msg)
    return bytes(msg.get_msgbuf())


def _param_read(mav, name, timeout=5.0):
    mav.mav.param_request_read_send(mav.target_system, 1, name.encode(), -1)
    m = _wait(mav, "PARAM_VALUE", lambda m: m.param_id == name, timeout)
    return None if m is None else m.param_value


def _request_version(mav):
    mav.mav.command_long_send(mav.target_system, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                              mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)


def _armed(hb) -> bool:
    return bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


def test_a_signed_client_is_served_and_every_reply_is_signed_with_the_key(signed_sitl):
    mav = signed_sitl.mav
    _sign(mav, KEY, link_id=1)  # no allow_unsigned_callback: an unsigned reply is BAD_DATA
    assert _param_read(mav, "MIS_TAKEOFF_ALT") == pytest.approx(1.0)
    _request_version(mav)
    ack = _wait(mav, "COMMAND_ACK", lambda m: m.command == mavlink.MAV_CMD_REQUEST_MESSAGE)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    items = um.load_mission(mission_path("square.waypoints"))
    um.upload(mav, items, timeout=10)
    assert len(um.download(mav, timeout=10)) == len(items)
    # A parameter change takes effect.
    _param_set(mav, "MIS_TAKEOFF_ALT", 1.5)
    assert _param_read(mav, "MIS_TAKEOFF_ALT") == pytest.approx(1.5)
    seen = _messages(mav, 1.5)
    assert not [m for m in seen if m.get_type() == "BAD_DATA"], seen
    assert any(m.get_type() == "HEARTBEAT" for m in seen)
    # Every reply was signed on the GCS link (link id 0) and verified with the key.
    assert all(m.get_signed() and m.get_link_id() == 0 for m in seen), seen
    signing = mav.mav.signing
    assert signing.goodsig_count > 20 and signing.badsig_count == 0
    # SETUP_SIGNING (signed, addressed to us) is refused with a STATUSTEXT: the key stays
    # the file's. (The read after it is handled after it: its answer, verified with the
    # file's key, shows the key did not change.)
    now = int((time.time() - EPOCH_2015) * 100_000)
    mav.mav.setup_signing_send(mav.target_system, 1, list(WRONG_KEY), now)
    text = _wait(mav, "STATUSTEXT", lambda m: "SETUP_SIGNING" in m.text)
    assert text is not None and "key file" in text.text, text
    assert text.severity <= mavlink.MAV_SEVERITY_WARNING
    assert _param_read(mav, "MIS_TAKEOFF_ALT") == pytest.approx(1.5)
    assert mav.mav.signing.badsig_count == 0


def test_an_unsigned_client_hears_heartbeats_but_is_not_served(signed_sitl):
    mav = signed_sitl.mav  # no key: it takes every frame, signed or not
    mav.mav.param_request_read_send(mav.target_system, 1, b"MIS_TAKEOFF_ALT", -1)
    _param_set(mav, "MIS_TAKEOFF_ALT", 2.5)
    _request_version(mav)
    mav.mav.mission_count_send(mav.target_system, 1, 3, 0)
    # No answer to any of them came before the answer to a signed request sent after them.
    assert _wait(mav, "HEARTBEAT", lambda m: m.type != mavlink.MAV_TYPE_GCS) is not None
    kinds = {m.get_type() for m in _after_marker(mav)}
    assert not kinds & {"PARAM_VALUE", "COMMAND_ACK", "AUTOPILOT_VERSION", "MISSION_REQUEST",
                        "MISSION_REQUEST_INT", "MISSION_ACK"}, kinds
    # The refused PARAM_SET changed nothing (read back by a signed client).
    assert _param_read(mav, "MIS_TAKEOFF_ALT") == pytest.approx(1.0)
    # The drops were counted and logged (debug, rate-limited, by reason).
    end = time.monotonic() + 3.0
    while "signing: dropped frames" not in signed_sitl.log() and time.monotonic() < end:
        time.sleep(0.1)
    assert "signing: dropped frames" in signed_sitl.log()
    c = _final_counts(signed_sitl)
    assert (c["unsigned"], c["rejected"], c["signed"]) == (4, 4, 2), c


def test_a_client_with_another_key_hears_heartbeats_but_is_not_served(signed_sitl):
    mav = signed_sitl.mav
    # Signs with the wrong key, and takes every frame it cannot verify (ours included), so
    # any answer from the vehicle would be seen.
    _sign(mav, WRONG_KEY, link_id=1, allow_unsigned_callback=lambda _mav, _id: True)
    mav.mav.param_request_read_send(mav.target_system, 1, b"MIS_TAKEOFF_ALT", -1)
    _param_set(mav, "MIS_TAKEOFF_ALT", 2.5)
    _request_version(mav)
    assert _wait(mav, "HEARTBEAT", lambda m: m.type != mavlink.MAV_TYPE_GCS) is not None
    assert mav.mav.signing.goodsig_count == 0 and mav.mav.signing.badsig_count > 0
    # No answer to any of them came before the answer to a request signed with the key.
    kinds = {m.get_type() for m in _after_marker(mav)}
    assert not kinds & {"PARAM_VALUE", "COMMAND_ACK", "AUTOPILOT_VERSION"}, kinds
    assert _param_read(mav, "MIS_TAKEOFF_ALT") == pytest.approx(1.0)
    c = _final_counts(signed_sitl)
    assert (c["bad_signature"], c["rejected"], c["signed"]) == (3, 3, 2), c


def test_a_replayed_signed_frame_and_a_stale_new_stream_are_refused(signed_sitl):
    mav = signed_sitl.mav
    _sign(mav, KEY, link_id=1)
    # The vehicle stays armed on the ground until told (no pre-flight auto-disarm).
    _param_set(mav, "COM_DISARM_PRFLT", 0.0)
    assert _param_read(mav, "COM_DISARM_PRFLT") == pytest.approx(0.0)

    # Arm (the estimator may need a moment): keep the bytes of the arm that was accepted.
    arm, end = None, time.monotonic() + 20
    while arm is None and time.monotonic() < end:
        msg = mav.mav.command_long_encode(mav.target_system, 1,
                                          mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                          1, 0, 0, 0, 0, 0, 0)
        mav.mav.send(msg)
        ack = _wait(mav, "COMMAND_ACK",
                    lambda m: m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        if ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED:
            arm = bytes(msg.get_msgbuf())
    assert arm is not None, "never armed"
    assert arm[2] & 0x01, "the captured frame is signed"
    mav.mav.command_long_send(mav.target_system, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                              0, 0, 0, 0, 0, 0, 0)
    assert _wait(mav, "HEARTBEAT", lambda m: m.type != mavlink.MAV_TYPE_GCS and not _armed(m))
    # Replayed: without signing the service would act on it again, or (inside its 3 s
    # duplicate window) send its ACK again; signing drops it before the service (counted as
    # a replay below). A fresh signed command sent after it is answered, and nothing for the
    # arm came before that answer; the next heartbeat is disarmed.
    mav.write(arm)
    _request_version(mav)
    seen = _until(mav, "COMMAND_ACK", lambda m: m.command == mavlink.MAV_CMD_REQUEST_MESSAGE)
    acks = [m for m in seen if m.get_type() == "COMMAND_ACK"
            and m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM]
    assert not acks, acks
    assert not any(_armed(m) for m in seen if m.get_type() == "HEARTBEAT"
                   and m.type != mavlink.MAV_TYPE_GCS), "the replayed arm armed the vehicle"
    hb = _wait(mav, "HEARTBEAT", lambda m: m.type != mavlink.MAV_TYPE_GCS)
    assert hb is not None and not _armed(hb), "the replayed arm armed the vehicle"

    # A parameter set, changed again, then the first one replayed (on both links).
    first = _param_set(mav, "MIS_TAKEOFF_ALT", 2.0)
    assert _wait(mav, "PARAM_VALUE", lambda m: m.param_id == "MIS_TAKEOFF_ALT").param_value == 2.0
    _param_set(mav, "MIS_TAKEOFF_ALT", 1.5)
    assert _wait(mav, "PARAM_VALUE", lambda m: m.param_id == "MIS_TAKEOFF_ALT").param_value == 1.5
    mav.write(first)
    api = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        api.sendto(first, ("127.0.0.1", api_ports(signed_sitl.instance)[0]))
    finally:
        api.close()
    # The API link answers its own peer (closed here); on this link, nothing came before the
    # answer to a signed request sent after the replay, and the value stayed.
    replies = [m for m in _after_marker(mav) if m.get_type() == "PARAM_VALUE"]
    assert not replies, replies
    _sign(mav, KEY, link_id=1)
    assert _param_read(mav, "MIS_TAKEOFF_ALT") == pytest.approx(1.5)

    # A new stream (link id 9) whose timestamps start two minutes ago: refused.
    now = int((time.time() - EPOCH_2015) * 100_000)
    _sign(mav, KEY, link_id=9, initial_timestamp=now - 120 * 100_000)
    _param_set(mav, "MIS_TAKEOFF_ALT", 3.0)
    _sign(mav, KEY, link_id=1)
    assert _param_read(mav, "MIS_TAKEOFF_ALT") == pytest.approx(1.5)
    # The same half a minute ago (link id 10): inside the window, accepted.
    _sign(mav, KEY, link_id=10, initial_timestamp=now - 30 * 100_000)
    _param_set(mav, "MIS_TAKEOFF_ALT", 3.0)
    assert _wait(mav, "PARAM_VALUE", lambda m: m.param_id == "MIS_TAKEOFF_ALT").param_value == 3.0
    # Refused: the arm, the parameter set on each link, the stale stream.
    c = _final_counts(signed_sitl)
    assert (c["replay"], c["stale"], c["rejected"]) == (3, 1, 4), c


def _int_param(v: int) -> float:
    """An INT32 parameter value as PARAM_SET carries it (bytewise)."""
    return struct.unpack("<f", struct.pack("<i", v))[0]


def test_unsigned_gcs_heartbeats_do_not_hold_off_the_link_loss_failsafe(signed_sitl_1x):
    signed_sitl = signed_sitl_1x
    mav = signed_sitl.mav
    _sign(mav, KEY, link_id=1)
    for name, value in (("COM_DL_LOSS_T", 5), ("NAV_DLL_ACT", 3)):  # 5 s, then land
        msg = mav.mav.param_set_encode(mav.target_system, 1, name.encode(), _int_param(value),
                                       mavlink.MAV_PARAM_TYPE_INT32)
        mav.mav.send(msg)
        assert _wait(mav, "PARAM_VALUE", lambda m, n=name: m.param_id == n) is not None
    end = time.monotonic() + 20
    while time.monotonic() < end:
        mav.mav.command_long_send(mav.target_system, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                  1, 0, 0, 0, 0, 0, 0)
        ack = _wait(mav, "COMMAND_ACK",
                    lambda m: m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        if ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED:
            break
    else:
        pytest.fail("never armed")
    mav.mav.command_long_send(mav.target_system, 1, mavlink.MAV_CMD_NAV_TAKEOFF, 0,
                              0, 0, 0, float("nan"), float("nan"), float("nan"), float("nan"))
    ack = _wait(mav, "COMMAND_ACK", lambda m: m.command == mavlink.MAV_CMD_NAV_TAKEOFF)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    # One signed ground-station heartbeat starts the link-loss monitor.
    mav.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    last_signed = time.monotonic()
    # From now on only unsigned ground-station heartbeats, twice a second (at 1x, so twice
    # a simulated second): the vehicle takes off, and 5 s after the signed one it lands.
    mav.disable_signing()
    texts, landed, next_hb = [], None, 0.0
    end = time.monotonic() + 30
    while landed is None and time.monotonic() < end:
        if time.monotonic() >= next_hb:
            mav.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            next_hb = time.monotonic() + 0.5
        m = mav.recv_match(type=["HEARTBEAT", "STATUSTEXT"], blocking=True, timeout=0.1)
        if m is None or m.get_srcSystem() != mav.target_system:
            continue
        if m.get_type() == "STATUSTEXT":
            texts.append(m.text)
        elif not _armed(m):
            landed = time.monotonic() - last_signed
    assert landed is not None, f"still armed 30 s after the last signed heartbeat: {texts}"
    assert any("ground station lost" in t for t in texts), texts
    print(f"disarmed {landed:.1f} s after the last signed heartbeat")
    assert 5.0 <= landed < 25.0, landed
    assert _final_counts(signed_sitl)["unsigned_allowed"] >= 8


def test_a_bad_key_file_stops_sitl_up_with_its_name_and_a_readable_one_is_warned_about(tmp_path):
    missing = os.path.join(str(tmp_path), "no-such.key")
    r = subprocess.run([sitl_bin(), "up", "--signing-key", missing], capture_output=True,
                       text=True, timeout=30)
    assert r.returncode == 2 and "no-such.key" in r.stderr, r.stderr
    short = os.path.join(str(tmp_path), "short.key")
    with open(short, "w", encoding="ascii") as fh:
        fh.write("0123456789abcdef" * 3 + "\n")
    r = subprocess.run([sitl_bin(), "up", "--signing-key", short], capture_output=True,
                       text=True, timeout=30)
    assert r.returncode == 2 and "48 hex digits" in r.stderr, r.stderr
    assert "0123456789abcdef" not in r.stderr
    # The autopilot alone: a key file others can read is used, with a warning. No simulator
    # answers, so it gives up after the connect timeout (exit 3).
    autopilot = os.path.join(os.path.dirname(sitl_bin()), "autopilot")
    # Port 1: nobody listens there, and no socket is ever handed it as an ephemeral port.
    r = subprocess.run([autopilot, "run", "--sim", "tcp:127.0.0.1:1",
                        "--connect-timeout", "0.5", "--gcs-port", "0", "--api-port", "0",
                        "--gcs-remote", "127.0.0.1:9", "--api-remote", "127.0.0.1:9",
                        "--signing-key", _write_key(tmp_path, 0o644)],
                       capture_output=True, text=True, timeout=30,
                       cwd=ROOT)
    assert "readable by other users" in r.stderr, r.stderr
    assert PASSPHRASE not in r.stderr


def test_mavproxy_with_the_same_passphrase_uploads_and_lists_a_mission(tmp_path):
    """MAVProxy 1.8.75's `signing key PASSPHRASE` derives the key as our key file does."""
    from test_mavproxy import Proxy

    passphrase = "mambo_sitl_signing"  # MAVProxy splits its arguments on spaces
    key = os.path.join(str(tmp_path), "mavproxy.key")
    with open(key, "w", encoding="ascii") as fh:
        fh.write(passphrase + "\n")
    os.chmod(key, 0o600)
    s = Sitl(tmp_path, extra_args=["--signing-key", key])
    proxy = None
    try:
        s.connect()
        s.disconnect()
        proxy = Proxy(s.gcs_url, str(tmp_path))
        proxy.wait_for(rf"online system {s.system_id}", 20)
        proxy.send("module load signing")
        proxy.wait_for(r"Loaded module signing", 10)
        proxy.send(f"signing key {passphrase}")
        proxy.wait_for(r"Setup signing key", 10)
        time.sleep(1.0)  # let the wp module finish its own start-up requests
        proxy.send(f"wp load {mission_path('square.waypoints')}")
        proxy.wait_for(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", 15)
        proxy.send("wp list")
        proxy.wait_for(r"Requesting 7 waypoints", 10)
    finally:
        if proxy is not None:
            proxy.close()
        assert s.stop() == 0


def _raw_send(datagram: bytes, port: int):
    """`datagram` to 127.0.0.1:`port` from a socket of its own (another source port)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.sendto(datagram, ("127.0.0.1", port))
    finally:
        sock.close()


def _set_and_see(mav, name, value):
    """A PARAM_SET whose echo carries `value`; returns the datagram as sent."""
    sent = _param_set(mav, name, value)
    echo = _wait(mav, "PARAM_VALUE", lambda m: m.param_id == name)
    assert echo is not None and echo.param_value == pytest.approx(value), echo
    return sent


@pytest.mark.parametrize("stop", ["sigint", "kill9"])
def test_a_signed_param_set_captured_before_a_restart_is_refused_after_it(tmp_path, stop):
    """Finding 1 of issue 18: the vehicle restarted (same key file, same parameter file) must
    not take a signed frame it took before the restart, sent again unchanged from another
    port: SIGINT (the state file is written at shutdown) and kill -9 (it is not: the boot
    time rule refuses it)."""
    env = dict(os.environ, RUST_LOG=LOG_FILTER)
    s = Sitl(tmp_path, extra_args=["--signing-key", _write_key(tmp_path)], env=env)
    try:
        mav = s.connect()
        _sign(mav, KEY, link_id=1)
        captured = _set_and_see(mav, "MIS_TAKEOFF_ALT", 2.0)
        assert captured[2] & 0x01, "the captured frame is signed"
        _set_and_see(mav, "MIS_TAKEOFF_ALT", 1.5)
        rc = s.restart(kill=stop == "kill9")
        assert stop == "kill9" or rc == 0, s.log()
        mav = s.connect()
        # A client started after the restart (another stream than the captured frame's):
        # its timestamps start at the clock.
        _sign(mav, KEY, link_id=2)
        _set_and_see(mav, "MIS_TAKEOFF_ALT", 1.5)
        spy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            spy.bind(("127.0.0.1", 0))
            spy.sendto(captured, ("127.0.0.1", 18570 + s.instance))
            # Handled before this read (one socket, in order): the value stayed.
            assert _param_read(mav, "MIS_TAKEOFF_ALT") == pytest.approx(1.5)
            spy.setblocking(False)
            try:
                got = spy.recv(4096)
            except BlockingIOError:
                got = b""
            assert not got, f"the replay's sender got an answer: {got!r}"
        finally:
            spy.close()
        c = _final_counts(s)
    finally:
        s.stop()
    assert c["stale"] == 1 and c["rejected"] == 1, c
    state = os.path.join(str(tmp_path), f"gcs.key-{s.instance}.timestamp")
    with open(state, encoding="ascii") as fh:
        assert fh.read().endswith(" clean\n")


def test_sixty_four_idle_signed_streams_do_not_lock_out_a_new_client(signed_sitl):
    """Finding 8 of issue 18: with the stream table full (64), a new client is served once
    the least recently heard stream has been silent 10 s; a frame of a forgotten stream sent
    again stays refused."""
    mav = signed_sitl.mav
    first = None
    for k in range(64):
        _sign(mav, KEY, link_id=100 + k)
        if k == 0:
            first = _set_and_see(mav, "MIS_TAKEOFF_ALT", 2.0)
        else:
            mav.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        # Paced under the receive budget (32 frames per 2 ms tick from one address): a
        # burst of 64 could be cut, and the table would not fill.
        time.sleep(0.005)
    filled = time.monotonic()
    # A new client now: the table is full of streams heard less than 10 s ago.
    _sign(mav, KEY, link_id=250)
    assert _param_read(mav, "MIS_TAKEOFF_ALT", timeout=1.0) is None
    value = None
    while value is None and time.monotonic() < filled + 20:
        value = _param_read(mav, "MIS_TAKEOFF_ALT", timeout=1.0)
    served = time.monotonic() - filled
    print(f"the new client was served {served:.1f} s after the table filled")
    assert value == pytest.approx(2.0), "the new client was never served"
    # The first stream's PARAM_SET again: refused (forgotten or not), the value stays.
    _set_and_see(mav, "MIS_TAKEOFF_ALT", 1.5)
    mav.write(first)
    assert _param_read(mav, "MIS_TAKEOFF_ALT") == pytest.approx(1.5)
    c = _final_counts(signed_sitl)
    assert c["too_many_streams"] >= 3 and c["stale"] + c["replay"] == 1, c


def _readme_snippet() -> str:
    with open(os.path.join(ROOT, "README.md"), encoding="utf-8") as fh:
        blocks = re.findall(r"```python\n(.*?)```", fh.read(), re.S)
    found = [b for b in blocks if "setup_signing" in b]
    assert found, "README.md has no pymavlink signing snippet"
    return found[0]


def test_the_readme_pymavlink_signing_snippet_as_written_gets_a_signed_answer(tmp_path):
    """Finding 8 of issue 18: the README's snippet, run as written (only the port changed to
    this test's), against `sitl up --signing-key` with the README's passphrase."""
    key = os.path.join(str(tmp_path), "gcs.key")
    with open(key, "w", encoding="ascii") as fh:
        fh.write("my long passphrase\n")
    os.chmod(key, 0o600)
    code = _readme_snippet()
    assert "udpin:127.0.0.1:14550" in code
    s = Sitl(tmp_path, extra_args=["--signing-key", key])
    try:
        s.connect()
        s.disconnect()
        code = code.replace("udpin:127.0.0.1:14550", f"udpin:127.0.0.1:{s.gcs_port}")
        env = {k: v for k, v in os.environ.items() if k != "MAVLINK20"}
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           timeout=30, env=env, cwd=str(tmp_path))
    finally:
        assert s.stop() == 0
    assert r.returncode == 0, r.stdout + r.stderr
    assert "MIS_TAKEOFF_ALT 1.0 signed" in r.stdout, r.stdout + r.stderr
