#!/usr/bin/env python3
"""The hover-and-circle scenario flown in RotorPy, timed: the peer figure for `sitl bench`.

The scenario (docs/performance.md, "RotorPy peer"; our own flight flies the same):
  * RotorPy world frame: x north, y west, z up. Our NED equivalent is (n, e, d) = (x, -y, -z).
  * t = 0: at rest, level, yaw 0, rotors at hover speed, at P0 = (0, 0, 1) m (NED z = -1 m).
  * 0 <= t < 10 s: hold P0.
  * t >= 10 s: a circle of radius 0.5 m about C = (0.5, 0, 1) m (0.5 m north of P0), so it
    starts at P0, flown clockwise seen from above (heading west first), period 10 s
    (angular speed pi/5 rad/s, speed pi/10 m/s). The angular speed ramps from 0 to pi/5 rad/s
    over the first --ramp seconds (default 1 s) with a quintic smoothstep, so position,
    velocity and acceleration are continuous at t = 10 s and jerk and snap are finite;
    the ramp costs half of its length in angle (4.95 turns by t = 60 s instead of 5).
    `--ramp 0` gives the jump instead (velocity steps to pi/10 m/s at t = 10 s).
  * yaw 0 throughout. Control at 1 / --t-step (default 200 Hz).

Vehicle: RotorPy's Multirotor with the Mambo's parameters from config/airframes/mambo.toml
(mapping below, `mambo_quad_params`); controller: RotorPy's SE3Control; no wind; the IMU and
motion-capture models RotorPy always runs are given zero noise, and the controller reads the
true state (use_mocap=False). RotorPy's own loop runs it: Environment(...).run(...).

Only Environment.run is timed (time.perf_counter; also time.process_time as cpu_s, which a
busy machine inflates less), not the import nor the set-up.

Usage: rotorpy_hover_circle.py [--duration 60] [--t-step 0.005] [--ramp 1.0] [--json]
                               [--max-error 0.25] [--airframe config/airframes/mambo.toml]
Exit status: 0 on success, 2 on bad input, 1 if the flight failed (RotorPy stopped it, the
state went non-finite, or the tracking error passed --max-error); the report is printed
either way.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import tomllib
from pathlib import Path

HOVER_UNTIL_S = 10.0
RADIUS_M = 0.5
PERIOD_S = 10.0
ALTITUDE_M = 1.0

DEFAULT_AIRFRAME = Path(__file__).resolve().parents[2] / "config" / "airframes" / "mambo.toml"


class InputError(Exception):
    """A bad command-line value or airframe file: reported with exit status 2."""


def mambo_quad_params(airframe: dict) -> dict:
    """RotorPy's quad_params dict (keys of rotorpy/vehicles/crazyflie_params.py) for the Mambo.

    `airframe` is the parsed mambo.toml. Keys with no counterpart in our model take
    crazyflie_params' value (documented in docs/performance.md).
    """
    import numpy as np
    from rotorpy.vehicles.crazyflie_params import quad_params as crazyflie

    body = airframe["body"]
    rotors = airframe["rotors"]
    mass = float(body["mass_kg"])
    g = float(body["gravity_m_s2"])
    k_eta = float(rotors["thrust_coefficient_n_per_rad2_s2"])
    a = float(rotors["arm_xy_m"])
    omega_max = math.sqrt(float(rotors["command_to_omega_sq_gain"]) * float(rotors["command_max"]))
    omega_hover = math.sqrt(mass * g / (4.0 * k_eta))
    # Our drag is linear and isotropic: F = -c * v_air. RotorPy's linear drag is the rotor
    # drag H_i = -omega_i * diag(k_d, k_d, k_z) * v_local,i, summed over the 4 rotors; at
    # hover speed that is -4 * omega_hover * k * v, so k = c / (4 * omega_hover).
    k_rotor_drag = float(body["linear_drag_n_s_m"]) / (4.0 * omega_hover)

    return {
        "mass": mass,
        "Ixx": float(body["inertia_xx_kg_m2"]),
        "Iyy": float(body["inertia_yy_kg_m2"]),
        "Izz": float(body["inertia_zz_kg_m2"]),
        "Ixy": 0.0,
        "Iyz": 0.0,
        "Ixz": 0.0,
        "num_rotors": 4,
        # Body frame FLU here (ours is FRD); Parrot order: front-left, front-right,
        # rear-right, rear-left. Same order as crazyflie_params' r1..r4.
        "rotor_pos": {
            "r1": np.array([a, a, 0.0]),
            "r2": np.array([a, -a, 0.0]),
            "r3": np.array([-a, -a, 0.0]),
            "r4": np.array([-a, a, 0.0]),
        },
        # Reaction torque about body +z (up): +1 for the rotors spinning clockwise seen from
        # above (ours 1 and 3), -1 for the others.
        "rotor_directions": np.array([1, -1, 1, -1]),
        "rI": np.array(crazyflie["rI"]),
        # RotorPy's body drag is quadratic; ours is linear (mapped to k_d, k_z below).
        "c_Dx": 0.0,
        "c_Dy": 0.0,
        "c_Dz": 0.0,
        "k_eta": k_eta,
        "k_m": float(rotors["torque_coefficient_n_m_per_rad2_s2"]),
        "k_d": k_rotor_drag,
        "k_z": k_rotor_drag,
        "k_h": crazyflie["k_h"],
        "k_flap": crazyflie["k_flap"],
        "tau_m": float(rotors["motor_time_constant_s"]),
        "rotor_speed_min": 0.0,
        "rotor_speed_max": omega_max,
        "motor_noise_std": 0.0,
        "k_w": crazyflie["k_w"],
        "k_v": crazyflie["k_v"],
        "kp_att": crazyflie["kp_att"],
        "kd_att": crazyflie["kd_att"],
    }


def hover_rotor_speed(params: dict) -> float:
    """Rotor speed (rad/s) at which the four rotors carry the weight (RotorPy's g = 9.81)."""
    return math.sqrt(params["mass"] * 9.81 / (4.0 * params["k_eta"]))


class HoverThenCircle:
    """RotorPy trajectory: hold P0 until `t0`, then the clockwise circle described above.

    update(t) returns RotorPy's flat outputs (x, x_dot, x_ddot, x_dddot, x_ddddot, yaw,
    yaw_dot, yaw_ddot) as numpy arrays, exact derivatives of the same curve.
    """

    def __init__(self, t0: float = HOVER_UNTIL_S, ramp_s: float = 1.0):
        import numpy as np

        self._np = np
        self.t0 = t0
        self.ramp_s = ramp_s
        self.radius = RADIUS_M
        self.omega = 2.0 * math.pi / PERIOD_S
        self.p0 = np.array([0.0, 0.0, ALTITUDE_M])
        self.centre = self.p0 + np.array([RADIUS_M, 0.0, 0.0])

    def angle(self, t: float) -> tuple[float, float, float, float, float]:
        """theta and its first four time derivatives at t (rad, rad/s, ...)."""
        w = self.omega
        tr = self.ramp_s
        dt = t - self.t0
        if dt <= 0.0:
            return (0.0, 0.0, 0.0, 0.0, 0.0)
        if dt < tr:
            s = dt / tr
            # theta_dot = w * (10 s^3 - 15 s^4 + 6 s^5): 0 -> w with zero slope and curvature
            # at both ends.
            th = w * tr * (2.5 * s**4 - 3.0 * s**5 + s**6)
            th1 = w * (10.0 * s**3 - 15.0 * s**4 + 6.0 * s**5)
            th2 = w / tr * (30.0 * s**2 - 60.0 * s**3 + 30.0 * s**4)
            th3 = w / tr**2 * (60.0 * s - 180.0 * s**2 + 120.0 * s**3)
            th4 = w / tr**3 * (60.0 - 360.0 * s + 360.0 * s**2)
            return (th, th1, th2, th3, th4)
        return (w * (0.5 * tr + (dt - tr)), w, 0.0, 0.0, 0.0)

    def update(self, t):
        np = self._np
        th, th1, th2, th3, th4 = self.angle(float(t))
        c, s = math.cos(th), math.sin(th)
        # p = C + r * u(theta), u = (-cos, sin, 0); u' = (sin, cos), u'' = -u, u''' = -u'.
        u = np.array([-c, s, 0.0])
        u1 = np.array([s, c, 0.0])
        r = self.radius
        x = self.centre + r * u
        x_dot = r * u1 * th1
        x_ddot = r * (-u * th1**2 + u1 * th2)
        x_dddot = r * (-u1 * th1**3 - 3.0 * u * th1 * th2 + u1 * th3)
        x_ddddot = r * (
            u * th1**4 - 6.0 * u1 * th1**2 * th2 - 3.0 * u * th2**2 - 4.0 * u * th1 * th3 + u1 * th4
        )
        return {
            "x": x,
            "x_dot": x_dot,
            "x_ddot": x_ddot,
            "x_dddot": x_dddot,
            "x_ddddot": x_ddddot,
            "yaw": 0.0,
            "yaw_dot": 0.0,
            "yaw_ddot": 0.0,
        }


def build_environment(params: dict, t_step: float, ramp_s: float):
    """RotorPy's Environment for the scenario (vehicle, SE3 controller, trajectory, sensors)."""
    import numpy as np
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.environments import Environment
    from rotorpy.sensors.external_mocap import MotionCapture
    from rotorpy.sensors.imu import Imu
    from rotorpy.vehicles.multirotor import Multirotor
    from rotorpy.wind.default_winds import NoWind

    sim_rate = 1.0 / t_step
    omega_h = hover_rotor_speed(params)
    initial_state = {
        "x": np.array([0.0, 0.0, ALTITUDE_M]),
        "v": np.zeros(3),
        "q": np.array([0.0, 0.0, 0.0, 1.0]),
        "w": np.zeros(3),
        "wind": np.zeros(3),
        "rotor_speeds": np.full(4, omega_h),
    }
    quiet = {"initial_bias": np.zeros(3), "noise_density": np.zeros(3), "random_walk": np.zeros(3)}
    imu = Imu(
        accelerometer_params=dict(quiet), gyroscope_params=dict(quiet), sampling_rate=sim_rate
    )
    mocap = MotionCapture(
        sampling_rate=sim_rate,
        mocap_params={
            "pos_noise_density": np.zeros(3),
            "vel_noise_density": np.zeros(3),
            "att_noise_density": np.zeros(3),
            "rate_noise_density": np.zeros(3),
            "vel_artifact_max": 0.0,
            "vel_artifact_prob": 0.0,
            "rate_artifact_max": 0.0,
            "rate_artifact_prob": 0.0,
        },
        with_artifacts=False,
    )
    return Environment(
        vehicle=Multirotor(params, initial_state=initial_state),
        controller=SE3Control(params),
        trajectory=HoverThenCircle(ramp_s=ramp_s),
        wind_profile=NoWind(),
        imu=imu,
        mocap=mocap,
        sim_rate=sim_rate,
    )


def tracking_errors(result, t_from: float, t_to: float) -> tuple[float, float, int]:
    """RMS and max 3-D position error (m) against the trajectory for t_from <= t <= t_to, and
    the number of samples."""
    import numpy as np

    t = result["time"]
    err = np.linalg.norm(result["state"]["x"] - result["flat"]["x"], axis=1)
    sel = err[(t >= t_from - 1e-9) & (t <= t_to + 1e-9)]
    if sel.size == 0:
        return (float("nan"), float("nan"), 0)
    return (float(np.sqrt(np.mean(sel**2))), float(np.max(sel)), int(sel.size))


def parse_args(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    p.add_argument("--duration", type=float, default=60.0, help="simulated seconds (default 60)")
    p.add_argument("--t-step", type=float, default=0.005, help="control period, s (default 0.005)")
    p.add_argument(
        "--ramp", type=float, default=1.0, help="angular-speed ramp at t = 10 s, s (0 = jump)"
    )
    p.add_argument("--max-error", type=float, default=0.25,
                   help="a tracking error above this (m) fails the run (exit 1; default 0.25)")
    p.add_argument("--airframe", type=Path, default=DEFAULT_AIRFRAME, help="airframe TOML")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    return p.parse_args(argv)


def validate(args: argparse.Namespace) -> None:
    if not math.isfinite(args.duration) or not 0.0 < args.duration <= 3600.0:
        raise InputError(f"--duration must be in (0, 3600] s, got {args.duration}")
    if not math.isfinite(args.t_step) or not 1e-4 <= args.t_step <= 0.1:
        raise InputError(f"--t-step must be in [0.0001, 0.1] s, got {args.t_step}")
    if args.t_step > args.duration:
        raise InputError(f"--t-step ({args.t_step}) is longer than --duration ({args.duration})")
    if not math.isfinite(args.ramp) or not 0.0 <= args.ramp <= 5.0:
        raise InputError(f"--ramp must be in [0, 5] s, got {args.ramp}")
    if not args.max_error > 0.0:
        raise InputError(f"--max-error must be > 0 m, got {args.max_error}")


def load_airframe(path: Path) -> dict:
    try:
        with path.open("rb") as f:
            airframe = tomllib.load(f)
    except OSError as e:
        raise InputError(f"cannot read airframe {path}: {e.strerror}") from e
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"airframe {path} is not valid TOML: {e}") from e
    needed = {
        "body": ["mass_kg", "inertia_xx_kg_m2", "inertia_yy_kg_m2", "inertia_zz_kg_m2",
                 "linear_drag_n_s_m", "gravity_m_s2"],
        "rotors": ["arm_xy_m", "thrust_coefficient_n_per_rad2_s2",
                   "torque_coefficient_n_m_per_rad2_s2", "command_to_omega_sq_gain",
                   "command_max", "motor_time_constant_s"],
    }
    for table, keys in needed.items():
        for key in keys:
            section = airframe.get(table)
            value = section.get(key) if isinstance(section, dict) else None
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise InputError(f"airframe {path}: {table}.{key} missing or not a number >= 0")
    if airframe["rotors"]["motor_time_constant_s"] <= 0:
        # RotorPy divides by tau_m: it has no instantaneous-motor mode.
        raise InputError(f"airframe {path}: rotors.motor_time_constant_s must be > 0 for RotorPy")
    return airframe


def run(args: argparse.Namespace) -> tuple[dict, list[str]]:
    """Fly the scenario; the report dict and what went wrong (empty: a clean flight)."""
    import numpy as np
    import rotorpy
    from rotorpy.simulate import ExitStatus

    params = mambo_quad_params(load_airframe(args.airframe))
    env = build_environment(params, args.t_step, args.ramp)

    start = time.perf_counter()
    cpu_start = time.process_time()
    result = env.run(t_final=args.duration, terminate=False, use_mocap=False)
    wall_s = time.perf_counter() - start
    cpu_s = time.process_time() - cpu_start

    steps = int(len(result["time"]) - 1)
    sim_s = float(result["time"][-1])
    circle_from = HOVER_UNTIL_S if args.duration > HOVER_UNTIL_S else 0.0
    rms, peak, n = tracking_errors(result, circle_from, sim_s)
    hover_rms, hover_peak, _ = tracking_errors(result, 0.0, min(HOVER_UNTIL_S, sim_s))
    finite = bool(np.all(np.isfinite(result["state"]["x"])))
    worst = max(peak, hover_peak)
    problems = []
    if not finite:
        problems.append("the state went non-finite")
    if result["exit"] not in (ExitStatus.TIMEOUT, ExitStatus.COMPLETE):
        problems.append(f"RotorPy stopped it: {result['exit'].value}")
    if not worst <= args.max_error:
        problems.append(f"it lost the reference: {worst:.3f} m off (limit --max-error "
                        f"{args.max_error} m)")
    report = {
        "peer": "rotorpy",
        "rotorpy_version": getattr(rotorpy, "__version__", None) or _dist_version("rotorpy"),
        "python_version": sys.version.split()[0],
        "numpy_version": np.__version__,
        "sim_s": round(sim_s, 9),
        "wall_s": wall_s,
        "steps": steps,
        "wall_s_per_sim_s": wall_s / sim_s if sim_s > 0 else float("nan"),
        "cpu_s": cpu_s,
        "t_step_s": args.t_step,
        "ramp_s": args.ramp,
        "rms_tracking_error_m": rms,
        "max_tracking_error_m": peak,
        "tracking_from_s": circle_from,
        "tracking_samples": n,
        "hover_max_error_m": hover_peak,
        "hover_rms_error_m": hover_rms,
        "exit_status": result["exit"].name if result["exit"] is not None else None,
    }
    return report, problems


def _dist_version(name: str) -> str | None:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(name)
    except PackageNotFoundError:
        return None


def main(argv: list[str] | None = None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        validate(args)
        try:
            import rotorpy  # noqa: F401
        except ImportError as e:
            print(f"rotorpy_hover_circle: rotorpy is not installed ({e}); "
                  "pip install -r gcs-scripts/requirements-bench.txt", file=sys.stderr)
            return 2
        report, problems = run(args)
    except InputError as e:
        print(f"rotorpy_hover_circle: {e}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(report))
    else:
        print(
            f"rotorpy {report['rotorpy_version']}: {report['sim_s']:.1f} s simulated in "
            f"{report['wall_s']:.2f} s wall ({report['steps']} steps of {args.t_step} s), "
            f"{report['wall_s_per_sim_s']:.4f} s wall per simulated s; tracking error from "
            f"t = {report['tracking_from_s']:g} s rms {report['rms_tracking_error_m'] * 100:.2f} cm, "
            f"max {report['max_tracking_error_m'] * 100:.2f} cm; exit {report['exit_status']}"
        )
    if problems:
        print("rotorpy_hover_circle: the flight failed: " + "; ".join(problems), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
