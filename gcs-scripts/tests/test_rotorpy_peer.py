"""peers/rotorpy_hover_circle.py: the RotorPy peer of `sitl bench` flies hover-then-circle.

The flight test runs 12 s of simulated time (10 s hover, then the 1 s ramp and 1 s of the
circle), about 15-20 s of wall time on an idle 2-core machine.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

pytest.importorskip("rotorpy", reason="rotorpy is in gcs-scripts/requirements-bench.txt")

import numpy as np  # noqa: E402

import rotorpy_hover_circle as peer  # noqa: E402  (peers/, on pytest's pythonpath)


def run_script(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, peer.__file__, *args], capture_output=True, text=True,
                          timeout=timeout)


def test_flat_outputs_are_the_time_derivatives_of_the_circle_through_the_ramp():
    traj = peer.HoverThenCircle()
    h = 1e-5
    chain = ["x", "x_dot", "x_ddot", "x_dddot"]
    # Across the hover, the 1 s ramp (10..11 s) and the steady circle; not at the ramp's
    # ends, where the snap steps (the jerk is continuous there).
    for t in [5.0, 10.2, 10.5, 10.9, 11.3, 17.0, 59.0]:
        lo, hi, mid = traj.update(t - h), traj.update(t + h), traj.update(t)
        for k, k_next in zip(chain, chain[1:] + ["x_ddddot"]):
            finite_diff = (hi[k] - lo[k]) / (2 * h)
            assert np.allclose(finite_diff, mid[k_next], atol=1e-4), (t, k, finite_diff,
                                                                    mid[k_next])
    # Starts at the hover point, 0.5 m radius about the point 0.5 m north, clockwise from
    # above (RotorPy y is west: it heads west first), pi/10 m/s once the ramp is done.
    assert np.allclose(traj.update(10.0)["x"], [0.0, 0.0, 1.0])
    assert np.allclose(traj.update(10.0)["x_dot"], 0.0)
    assert traj.update(10.5)["x_dot"][1] > 0.0
    for t in [11.0, 23.4, 47.7]:
        out = traj.update(t)
        assert math.isclose(np.linalg.norm(out["x"] - [0.5, 0.0, 1.0]), 0.5, rel_tol=1e-12)
        assert math.isclose(np.linalg.norm(out["x_dot"]), math.pi / 10, rel_tol=1e-12)
        assert math.isclose(np.linalg.norm(out["x_ddot"]), 0.5 * (math.pi / 5) ** 2,
                            rel_tol=1e-12)
    # After the ramp the angle is w * (t - 10.5): the far side of the circle at t = 15.5 s.
    assert np.allclose(traj.update(15.5)["x"], [1.0, 0.0, 1.0], atol=1e-12)


def test_mambo_parameters_map_onto_rotorpy_keys():
    params = peer.mambo_quad_params(peer.load_airframe(peer.DEFAULT_AIRFRAME))
    assert params["mass"] == 0.063 and params["Izz"] == 1.0e-4
    assert params["k_eta"] == 4.72e-8 and params["k_m"] == 1.139e-10
    assert params["tau_m"] == 0.02
    assert math.isclose(params["rotor_speed_max"], math.sqrt(13840.8 * 500), rel_tol=1e-12)
    assert np.allclose(params["rotor_pos"]["r1"], [0.04412, 0.04412, 0.0])
    # Linear drag 0.01 N*s/m at hover rotor speed (about 1809 rad/s).
    assert math.isclose(4 * params["k_d"] * peer.hover_rotor_speed(params), 0.01, rel_tol=1e-12)
    assert 1800 < peer.hover_rotor_speed(params) < 1820


def test_hover_then_circle_reports_its_timing_and_tracks_within_centimetres():
    done = run_script("--duration", "12", "--json")
    assert done.returncode == 0, done.stdout + done.stderr
    lines = done.stdout.strip().splitlines()
    assert len(lines) == 1, done.stdout
    report = json.loads(lines[0])
    assert report["peer"] == "rotorpy"
    assert report["rotorpy_version"] == "3.0.0"
    assert report["t_step_s"] == 0.005
    assert math.isclose(report["sim_s"], 12.0, abs_tol=1e-6)
    assert report["steps"] == 2400
    assert report["wall_s"] > 0.0
    assert math.isclose(report["wall_s_per_sim_s"], report["wall_s"] / report["sim_s"],
                        rel_tol=1e-9)
    assert report["exit_status"] == "TIMEOUT"
    # Starting in equilibrium, the hover holds the point exactly.
    assert report["hover_max_error_m"] < 1e-3
    # The circle part (t >= 10 s): the SE3 controller follows within a few centimetres.
    assert report["tracking_from_s"] == 10.0 and report["tracking_samples"] == 401
    assert 0.0 < report["rms_tracking_error_m"] < 0.03
    assert report["rms_tracking_error_m"] <= report["max_tracking_error_m"] < 0.05


@pytest.mark.parametrize("args, word", [
    (["--duration", "0"], "--duration"),
    (["--duration", "nan"], "--duration"),
    (["--t-step", "-0.005"], "--t-step"),
    (["--duration", "0.001", "--t-step", "0.005"], "--t-step"),
    (["--ramp", "9"], "--ramp"),
    (["--max-error", "0"], "--max-error"),
    (["--airframe", "/nonexistent/mambo.toml"], "cannot read airframe"),
])
def test_bad_input_exits_2_naming_it(args, word, capsys):
    assert peer.main(args) == 2
    out, err = capsys.readouterr()
    assert word in err
    assert out == ""


def test_an_airframe_without_a_motor_lag_is_refused(tmp_path, capsys):
    text = open(peer.DEFAULT_AIRFRAME).read().replace("motor_time_constant_s = 0.02",
                                                      "motor_time_constant_s = 0.0")
    path = tmp_path / "instant.toml"
    path.write_text(text)
    assert peer.main(["--airframe", str(path)]) == 2
    assert "motor_time_constant_s must be > 0" in capsys.readouterr().err


def test_a_vehicle_that_cannot_lift_itself_fails_the_run_with_its_report(tmp_path, capsys):
    # A fifth of the full-throttle command: 0.26 N of thrust at most for a 0.62 N weight.
    text = open(peer.DEFAULT_AIRFRAME).read().replace("command_max = 500.0", "command_max = 100.0")
    path = tmp_path / "weak.toml"
    path.write_text(text)
    assert peer.main(["--airframe", str(path), "--duration", "1", "--json"]) == 1
    out, err = capsys.readouterr()
    report = json.loads(out)
    # It falls at up to 5.7 m/s^2 (the rotors spin down from hover speed with tau = 0.02 s):
    # 2.7 m in 1 s, far past the 0.25 m limit.
    assert 2.5 < report["hover_max_error_m"] < 2.85
    assert "lost the reference" in err and "--max-error 0.25" in err
