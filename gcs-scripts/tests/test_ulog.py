"""The autopilot's ULog flight logs, read by pyulog (pinned in requirements.txt) as PX4
users read theirs: its Python API and its ulog_info / ulog2csv / ulog_params commands."""

from __future__ import annotations

import csv
import glob
import json
import os
import signal
import struct
import subprocess
import sys
import time

import numpy as np
from pyulog import ULog

from conftest import ROOT, Sitl, claim_instances, sitl_bin
from mambo_gcs.pymavlink_link import mavlink, recv_from_target

BIN = os.path.dirname(sys.executable)

# PX4's topics we log (and ours), with the rate each is logged at, Hz of simulated time.
RATES_HZ = {
    "vehicle_attitude": 50, "vehicle_local_position": 50, "vehicle_global_position": 10,
    "sensor_combined": 100, "vehicle_attitude_setpoint": 50,
    "vehicle_local_position_setpoint": 50, "actuator_motors": 50, "battery_status": 5,
    "estimator_status": 5, "apid_gains": 50, "sim_truth": 50,
}
ON_CHANGE = ["vehicle_status", "vehicle_land_detected", "mission_result", "vehicle_command",
             "vehicle_command_ack"]


def _messages_end_on_a_boundary(path: str) -> int:
    """Walk the file's messages by their size fields; the count (asserts no partial one)."""
    with open(path, "rb") as fh:
        data = fh.read()
    assert data[:7] == b"ULog\x01\x12\x35", data[:8]
    i, n = 16, 0
    while i < len(data):
        assert i + 3 <= len(data), f"partial message header at {i} of {len(data)}"
        size = struct.unpack_from("<H", data, i)[0]
        assert i + 3 + size <= len(data), f"partial message at {i} of {len(data)}"
        i += 3 + size
        n += 1
    return n


def _rows(path: str) -> dict[int, dict]:
    with open(path, newline="") as fh:
        return {int(r["time_us"]): r for r in csv.DictReader(fh)}


def _fly(tmp_path, *args) -> tuple[dict, str, str]:
    """`sitl fly ARGS --json` into tmp_path: its report, the one ULog it wrote and the
    folder of its CSV logs."""
    instance, locks = claim_instances(1)
    try:
        done = subprocess.run(
            [sitl_bin(), "fly", *args, "--json", "--instance", str(instance),
             "--out", str(tmp_path)],
            cwd=ROOT, capture_output=True, text=True, timeout=300)
    finally:
        for fh in locks:
            fh.close()
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads(done.stdout.strip().splitlines()[-1])
    # One flight, one file, in PX4's folder layout.
    (path,) = report["ulog"]
    logs = os.path.dirname(os.path.dirname(path))
    day, name = os.path.relpath(path, logs).split(os.sep)
    assert len(day) == 10 and day[4] == day[7] == "-", path
    assert len(name) == 12 and name.endswith(".ulg") and name[2] == name[5] == "_", path
    return report, path, os.path.dirname(logs)


def test_a_60_s_flight_log_reads_in_pyulog_with_px4_topics_rates_params_and_the_truth(tmp_path):
    report, path, csv_dir = _fly(tmp_path, "hover", "--hold", "60")
    _messages_end_on_a_boundary(path)

    u = ULog(path)
    names = {d.name for d in u.data_list}
    assert set(RATES_HZ) | set(ON_CHANGE) <= names, sorted(names)
    duration_s = (u.last_timestamp - u.start_timestamp) * 1e-6
    assert duration_s > 60.0, duration_s
    print(f"\n{os.path.getsize(path)} bytes, {duration_s:.1f} s armed")
    for topic, hz in RATES_HZ.items():
        t = u.get_dataset(topic).data["timestamp"]
        rate = (len(t) - 1) / ((t[-1] - t[0]) * 1e-6)
        print(f"  {topic:<34} {len(t):6d} samples {rate:7.2f} Hz")
        assert abs(rate - hz) <= 0.02 * hz, (topic, rate)
        assert np.all(np.diff(t.astype(np.int64)) > 0), topic
    assert u.initial_parameters["MPC_XY_CRUISE"] > 0
    assert len(u.initial_parameters) >= 100
    assert u.msg_info_dict["sys_controller"] == "apid"
    # The commands the ground station sent in flight (take-off, land) and their answers.
    commands = u.get_dataset("vehicle_command").data["command"]
    acks = u.get_dataset("vehicle_command_ack").data
    assert {mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_CMD_NAV_LAND} <= set(commands), commands
    assert np.all(np.isin(acks["command"], commands)), (acks["command"], commands)
    # The flight's own commands were accepted (the log also keeps the last 2 s before
    # arming: arming attempts refused while the estimator initialised may be there).
    flight = np.isin(acks["command"], [mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_CMD_NAV_LAND])
    assert np.all(acks["result"][flight] == mavlink.MAV_RESULT_ACCEPTED), acks
    arms = acks["result"][acks["command"] == mavlink.MAV_CMD_COMPONENT_ARM_DISARM]
    assert arms[-1] == mavlink.MAV_RESULT_ACCEPTED, arms
    status = u.get_dataset("vehicle_status").data
    assert {17, 4, 18} <= set(status["nav_state"]), "take-off, hold and land were logged"
    assert status["arming_state"][0] == 2

    # vehicle_local_position is the estimate the autopilot's CSV log has at the same steps,
    # and its error against the simulator's own truth log is the estimator's error.
    lp = u.get_dataset("vehicle_local_position").data
    truth = u.get_dataset("sim_truth").data
    assert np.array_equal(lp["timestamp"], truth["timestamp"])
    ap = _rows(os.path.join(csv_dir, "autopilot.csv"))
    sim = _rows(os.path.join(csv_dir, "simulator.csv"))
    est_err, log_err, truth_err, same = [], [], [], 0
    for i, t in enumerate(lp["timestamp"]):
        t = int(t)
        a, s = ap[t], sim[t]
        est = np.array([float(a[k]) for k in ("est_n_m", "est_e_m", "est_d_m")])
        got = np.array([lp["x"][i], lp["y"][i], lp["z"][i]], dtype=float)
        same += np.all(np.abs(got - est) <= 1e-6 * np.maximum(1.0, np.abs(est)))
        real = np.array([float(s[k]) for k in ("pos_n_m", "pos_e_m", "pos_d_m")])
        log_err.append(np.linalg.norm(got - real))
        est_err.append(float(a["est_pos_err_m"]))
        tr = np.array([truth["x"][i], truth["y"][i], truth["z"][i]], dtype=float)
        truth_err.append(np.linalg.norm(tr - real))
    n = len(lp["timestamp"])
    rms = lambda v: float(np.sqrt(np.mean(np.square(v))))
    print(f"  local position vs the simulator's truth: RMS {rms(log_err) * 1e3:.1f} mm, "
          f"max {max(log_err) * 1e3:.1f} mm; the estimator's (CSV) RMS "
          f"{rms(est_err) * 1e3:.1f} mm; sim_truth vs the truth log max "
          f"{max(truth_err) * 1e3:.1f} mm")
    print(f"  sitl fly's own figure against the exact truth, every step while armed: RMS "
          f"{report['estimator_rms_m'] * 1e3:.1f} mm, max {report['estimator_max_m'] * 1e3:.1f} mm")
    assert same == n, f"{n - same} of {n} samples differ from the CSV's estimate"
    # Against the exact truth the log's error is the estimator's (sitl fly's figure over
    # every armed step; the log has every 4th): no larger, and the same RMS.
    assert max(log_err) <= report["estimator_max_m"] + 1e-4, (max(log_err), report)
    assert abs(rms(log_err) - report["estimator_rms_m"]) <= 0.1 * report["estimator_rms_m"]
    # The CSV's own error is against HIL_STATE_QUATERNION's truth, whose lat/lon are
    # 1e-7 deg integers (about 1 cm): it agrees to within that, and so does sim_truth.
    assert abs(rms(log_err) - rms(est_err)) <= 0.005, (rms(log_err), rms(est_err))
    assert max(truth_err) <= 0.01

    # PX4's command-line tools read it too.
    info = subprocess.run([os.path.join(BIN, "ulog_info"), path], capture_output=True,
                          text=True, timeout=60)
    assert info.returncode == 0, info.stderr
    for topic in RATES_HZ:
        assert topic in info.stdout, topic
    assert "No Dropouts" in info.stdout, info.stdout
    out = tmp_path / "csv"
    out.mkdir()
    exp = subprocess.run([os.path.join(BIN, "ulog2csv"), "-o", str(out), path],
                         capture_output=True, text=True, timeout=120)
    assert exp.returncode == 0, exp.stderr
    exported = {os.path.basename(p) for p in glob.glob(str(out / "*.csv"))}
    for topic in list(RATES_HZ) + ON_CHANGE:
        # <log name>_<topic>_<multi id>.csv
        assert any(e.endswith(f"_{topic}_0.csv") for e in exported), (topic, exported)
    with open(next(iter(glob.glob(str(out / "*_vehicle_local_position_0.csv"))))) as fh:
        assert sum(1 for _ in fh) == n + 1
    params = subprocess.run([os.path.join(BIN, "ulog_params"), path], capture_output=True,
                            text=True, timeout=60)
    assert params.returncode == 0, params.stderr
    lines = params.stdout.splitlines()
    assert len(lines) == len(u.initial_parameters), len(lines)
    assert any(line.startswith("MPC_XY_CRUISE,") for line in lines)


def test_a_mission_log_has_the_mission_its_commands_and_its_progress(tmp_path):
    report, path, _ = _fly(tmp_path, "orbit")
    assert report["mission_finished"] and report["landed"], report
    u = ULog(path)
    cmd = u.get_dataset("vehicle_command").data
    # sitl fly arms (retrying while the estimator initialises), then asks for PX4's
    # AUTO.MISSION (DO_SET_MODE 4/4). The log holds the 2 s (simulated) before arming: on a
    # loaded machine its SET_MESSAGE_INTERVAL can fall in them, and a DO_SET_MODE whose
    # ACK came late is sent again (a retransmission, logged as received).
    c = [int(v) for v in cmd["command"]]
    arm, mode = mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_CMD_DO_SET_MODE
    assert c[-1] == mode and arm in c and c.index(arm) < c.index(mode), c
    assert set(c) <= {mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, arm, mode}, c
    modes = [k for k, v in enumerate(c) if v == mode]
    assert all((cmd["param2"][k], cmd["param3"][k]) == (4, 4) for k in modes), cmd
    assert cmd["source_system"][-1] == 255
    result = u.get_dataset("mission_result").data
    assert result["seq_total"][-1] > 0 and result["finished"][-1] == 1, result
    assert result["seq_reached"][-1] == result["seq_total"][-1] - 1, result
    status = u.get_dataset("vehicle_status").data
    assert 3 in status["nav_state"], "AUTO_MISSION was logged"
    texts = [m.message for m in u.logged_messages]
    print("\n" + "\n".join(texts))


def _command(mav, command: int, *params: float):
    p = list(params) + [0.0] * (7 - len(params))
    mav.mav.command_long_send(mav.target_system, 1, command, 0, *p)


def test_a_log_cut_by_kill_9_mid_flight_still_parses_up_to_its_last_second(tmp_path):
    s = Sitl(tmp_path, "5")
    try:
        mav = s.connect()
        deadline = time.monotonic() + 60
        armed_at = None
        last_ms = 0
        next_try = 0.0
        while time.monotonic() < deadline:
            m = recv_from_target(mav, ["HEARTBEAT", "ATTITUDE"], deadline, 0.5)
            if m is None:
                continue
            if m.get_type() == "ATTITUDE":
                last_ms = m.time_boot_ms
            elif m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
                if armed_at is None:
                    armed_at = last_ms
                    _command(mav, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"),
                             float("nan"), float("nan"), 1.5)
            elif armed_at is None and time.monotonic() >= next_try:
                _command(mav, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
                next_try = time.monotonic() + 1.0
            if armed_at is not None and last_ms >= armed_at + 8000:
                break
        assert armed_at is not None and last_ms >= armed_at + 8000, (armed_at, last_ms)
        # sitl up's children: the simulator and the autopilot (Linux /proc).
        with open(f"/proc/{s.proc.pid}/task/{s.proc.pid}/children") as fh:
            children = fh.read().split()
        pids = []
        for pid in children:
            with open(f"/proc/{pid}/comm") as fh:
                if fh.read().strip() == "autopilot":
                    pids.append(int(pid))
        assert len(pids) == 1, children
        os.kill(pids[0], signal.SIGKILL)
        seen_s = last_ms * 1e-3
    finally:
        s.stop()
    (path,) = glob.glob(os.path.join(s.log_dir, "*", "*.ulg"))
    n = _messages_end_on_a_boundary(path)
    u = ULog(path)
    t = u.get_dataset("vehicle_local_position").data["timestamp"]
    last_s = float(t[-1]) * 1e-6
    print(f"\nkilled at >= {seen_s:.2f} s simulated (as the GCS saw it); the log has {n} "
          f"messages up to {last_s:.2f} s")
    # Written at least every simulated second: at most the last second is lost (the last
    # position sample is then up to one 50 Hz period older).
    assert last_s >= seen_s - 1.0 - 0.02 - 1e-6, (last_s, seen_s)
    z = u.get_dataset("vehicle_local_position").data["z"]
    assert float(np.min(z)) < -1.0, "the climb is in the log"
