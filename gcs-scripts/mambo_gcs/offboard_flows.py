"""The Offboard flows of offboard.py (MAVSDK 4.1) and offboard_classic.py (the classic
asyncio API), without MAVSDK: their names and bars, the simulator's truth log, the samples
both scripts record, and the tracking figures computed from either.

MAVSDK-Python's offboard examples, at the Mambo's scale (63 g; envelope: 10 m up, 5 m/s,
2 m/s up, 1 m/s down):

- `position`: 5 m up, the corners of a 5 m square, a setpoint each 10 s; figure: the
  error at the end of each hold (bar `BARS["position_m"]`);
- `velocity`: 1 m/s north for 4 s, 1 m/s east for 4 s, stop; figure: the velocity error
  on each leg from 1 s after its setpoint to its end (`velocity_m_s`);
- `velocity_body`: 1 m/s forward with a 20 deg/s yaw rate for 8 s; figure: the speed
  along the path and the yaw rate against the command after 1 s (no bar);
- `position_velocity`: a straight line at 1 m/s, the position setpoint moving along it
  with the velocity as feed-forward; figure: the along- and cross-track error and the
  velocity error after 1 s (no bar);
- `attitude`: steps of roll +8, roll -8, pitch +8 and level, 1.5 s each, at the thrust
  that holds the height (`attitude_thrust`); figure: the roll and pitch error from 0.5 s
  after each step to its end (`attitude_deg`).

Every time here is the vehicle's (the simulator's clock: the truth log's `time_us`, which
the autopilot's `time_boot_ms` follows in lockstep), in seconds, so the flows and their
windows are the same at any `sitl up --speed`. A flow is recorded as a plan (a dict of
plain numbers: setpoints and the vehicle times they were held); `figures(flow, plan,
track)` measures it on a `Track`: the `TruthLog` of `sitl up --sim-log FILE`, or the
estimate samples a script recorded from MAVSDK telemetry. `result`, `describe`, `misses` and
`summary` turn the figures into what the scripts print and return; `add_arguments` is the
command line both scripts share.
"""

from __future__ import annotations

import bisect
import math

FLOWS = ("position", "velocity", "velocity_body", "position_velocity", "attitude")

# The Mambo's hover thrust, a fraction of full thrust (docs/architecture.md: 0.3267 N per
# rotor at full command, thrust/weight 2.11, hover at c = 0.473).
HOVER_THRUST = 0.473

# The bars of the issue, on truth (velocity_body and position_velocity have figures but no
# bar), and the settling times before each window starts.
BARS = {
    "position_m": 0.2,        # position: error at the end of each hold
    "velocity_m_s": 0.3,      # velocity: velocity error on each leg after 1 s
    "attitude_deg": 3.0,      # attitude: roll and pitch error of each step after 0.5 s
}
BARRED = ("position", "velocity", "attitude")
VELOCITY_SETTLE_S = 1.0
ATTITUDE_SETTLE_S = 0.5
# Finite differences of yaw over this span give the yaw rate (the scripts sample the
# estimate every 50 ms of wall time).
YAW_RATE_SPAN_S = 0.25


# The flows' plans (vehicle seconds, m, m/s, deg).
POSITION_HOLD_S = 10.0
VELOCITY_LEGS = (((1.0, 0.0, 0.0), 4.0), ((0.0, 1.0, 0.0), 4.0))
ATTITUDE_STEPS = ((8.0, 0.0), (-8.0, 0.0), (0.0, 8.0), (0.0, 0.0))
ATTITUDE_STEP_S = 1.5
# After a flow: velocity 0 for STOP_S, then a position hold for HOLD_S; a hover point is
# "reached" within these tolerances of the estimate, then held SETTLE_S.
STOP_S = 2.0
HOLD_S = 2.0
SETTLE_S = 1.0
REACHED_M = (0.2, 0.15)         # horizontal, vertical
REACHED_M_S = 0.2
REACHED_DEG = 5.0
# Wall seconds to wait for the truth log to reach the end of a flow (it is written at least
# once per wall second).
TRUTH_WAIT_S = 10.0


def square(side: float) -> list[tuple[float, float]]:
    """The position flow's corners (north, east): home, N, NE, E, home."""
    return [(0.0, 0.0), (side, 0.0), (side, side), (0.0, side), (0.0, 0.0)]


def settled(pos, vel, yaw_deg: float, sp, sp_yaw_deg: float) -> bool:
    """The estimate (position, velocity NED, yaw) is at setpoint `sp`, yaw `sp_yaw_deg`,
    within REACHED_* (and finite)."""
    values = (*pos, *vel, yaw_deg)
    return (all(math.isfinite(v) for v in values)
            and math.hypot(pos[0] - sp[0], pos[1] - sp[1]) < REACHED_M[0]
            and abs(pos[2] - sp[2]) < REACHED_M[1]
            and math.hypot(*vel) < REACHED_M_S
            and abs(math.degrees(wrap_pi(math.radians(yaw_deg - sp_yaw_deg)))) < REACHED_DEG)


def heading(yaw_deg: float) -> float:
    """A heading to hold: `yaw_deg` rounded to the degree, in [0, 360)."""
    return float(round(yaw_deg) % 360)


def fmt(v) -> str:
    """A vector as "(1.00, -2.00, 0.00)"."""
    return "(" + ", ".join(f"{x:.2f}" for x in v) + ")"


def attitude_thrust(roll_deg: float, pitch_deg: float, hover: float = HOVER_THRUST) -> float:
    """Thrust (fraction of full) that holds the height at this tilt: hover/(cos r cos p)."""
    return hover / (math.cos(math.radians(roll_deg)) * math.cos(math.radians(pitch_deg)))


def euler_from_quaternion(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """Roll, pitch, yaw (rad, 3-2-1 as MAVSDK's EulerAngle) of a body-to-NED quaternion."""
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def wrap_pi(a: float) -> float:
    """`a` (rad) in [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


# --- samples ---------------------------------------------------------------------------------

class Track:
    """Samples in vehicle time (s, increasing): position NED (m), velocity NED (m/s),
    roll, pitch, yaw (rad)."""

    FIELDS = ("t", "n", "e", "d", "vn", "ve", "vd", "roll", "pitch", "yaw")

    def __init__(self):
        for f in self.FIELDS:
            setattr(self, f, [])

    def __len__(self) -> int:
        return len(self.t)

    def add(self, t, n, e, d, vn, ve, vd, roll, pitch, yaw) -> None:
        """One sample; ignored unless later than the last one and finite."""
        values = (t, n, e, d, vn, ve, vd, roll, pitch, yaw)
        if (self.t and t <= self.t[-1]) or not all(math.isfinite(v) for v in values):
            return
        for f, v in zip(self.FIELDS, values):
            getattr(self, f).append(float(v))

    def end(self) -> float:
        """Time of the last sample (-inf when empty)."""
        return self.t[-1] if self.t else -math.inf

    def indices(self, t0: float, t1: float) -> range:
        """Samples with t0 <= t <= t1."""
        return range(bisect.bisect_left(self.t, t0), bisect.bisect_right(self.t, t1))

    def at(self, t: float) -> int:
        """The last sample at or before `t` (the first if none is)."""
        if not self.t:
            raise ValueError("no samples")
        return max(bisect.bisect_right(self.t, t) - 1, 0)

    def yaw_rate(self, i: int, t_max: float = math.inf) -> float:
        """Yaw rate (rad/s) from sample i over the next YAW_RATE_SPAN_S; NaN if that span
        ends after `t_max` or after the last sample."""
        j = bisect.bisect_left(self.t, self.t[i] + YAW_RATE_SPAN_S)
        if j >= len(self.t) or self.t[j] > t_max:
            return math.nan
        return wrap_pi(self.yaw[j] - self.yaw[i]) / (self.t[j] - self.t[i])


class TruthLog(Track):
    """The simulator's truth, `sitl up --sim-log FILE` (header time_us, pos_n_m, pos_e_m,
    pos_d_m, vel_n_m_s, vel_e_m_s, vel_d_m_s, q_w, q_x, q_y, q_z, rate_p_rad_s, ...): NED
    about the start point, z down, quaternion body (FRD) to NED, one row per 5 ms step.

    The simulator writes whole rows at least once per simulated and per wall second, so the
    log can be read while it flies: `update()` reads the rows added since the last call."""

    COLUMNS = ("time_us", "pos_n_m", "pos_e_m", "pos_d_m", "vel_n_m_s", "vel_e_m_s",
               "vel_d_m_s", "q_w", "q_x", "q_y", "q_z")

    def __init__(self, path: str):
        super().__init__()
        self.path = path
        self._offset = 0
        self._columns: tuple[int, ...] | None = None

    def update(self) -> int:
        """Read the complete rows written since the last call; how many were added."""
        try:
            with open(self.path, "rb") as fh:
                fh.seek(self._offset)
                chunk = fh.read()
        except FileNotFoundError:
            return 0
        end = chunk.rfind(b"\n")
        if end < 0:
            return 0
        self._offset += end + 1
        lines = chunk[:end].decode("ascii").splitlines()
        if self._columns is None:
            header = lines.pop(0).strip().split(",")
            missing = [c for c in self.COLUMNS if c not in header]
            if missing:
                raise ValueError(f"{self.path}: no column {missing} in {header}")
            self._columns = tuple(header.index(c) for c in self.COLUMNS)
        before = len(self)
        it, i_n, i_e, i_d, i_vn, i_ve, i_vd, i_w, i_x, i_y, i_z = self._columns
        for line in lines:
            r = line.split(",")
            roll, pitch, yaw = euler_from_quaternion(float(r[i_w]), float(r[i_x]),
                                                     float(r[i_y]), float(r[i_z]))
            self.add(int(r[it]) * 1e-6, float(r[i_n]), float(r[i_e]), float(r[i_d]),
                     float(r[i_vn]), float(r[i_ve]), float(r[i_vd]), roll, pitch, yaw)
        return len(self) - before

    def covers(self, t: float) -> bool:
        """True once the log has rows up to vehicle time `t` (reads new rows first)."""
        if self.end() < t:
            self.update()
        return self.end() >= t


# --- figures ---------------------------------------------------------------------------------

def _window(track: Track, t0: float, t1: float, what: str) -> range:
    idx = track.indices(t0, t1)
    if len(idx) == 0:
        raise ValueError(f"no samples for {what} in [{t0:.2f}, {t1:.2f}] s "
                         f"(track {track.t[0] if track.t else None}..{track.end()})")
    return idx


def _rms(xs) -> float:
    xs = list(xs)
    return math.sqrt(sum(x * x for x in xs) / len(xs))


def position_figures(plan: dict, track: Track) -> dict:
    """Per hold: the distance from the setpoint at the end of the hold."""
    holds = []
    for h in plan["holds"]:
        i = track.at(h["t1"])
        p = (track.n[i], track.e[i], track.d[i])
        holds.append({"setpoint": tuple(h["setpoint"]),
                      "error_m": math.dist(p, h["setpoint"]),
                      "at": p})
    return {"holds": holds, "worst_m": max(h["error_m"] for h in holds)}


def velocity_figures(plan: dict, track: Track) -> dict:
    """Per leg, from VELOCITY_SETTLE_S after its setpoint to its end: the worst and RMS
    norm of (velocity - command), and the mean velocity."""
    legs = []
    for leg in plan["legs"]:
        idx = _window(track, leg["t0"] + VELOCITY_SETTLE_S, leg["t1"], "a velocity leg")
        cmd = leg["velocity"]
        errs = [math.dist((track.vn[i], track.ve[i], track.vd[i]), cmd) for i in idx]
        mean = tuple(sum(getattr(track, f)[i] for i in idx) / len(idx)
                     for f in ("vn", "ve", "vd"))
        legs.append({"velocity": tuple(cmd), "worst_m_s": max(errs), "rms_m_s": _rms(errs),
                     "mean": mean})
    return {"legs": legs, "worst_m_s": max(leg["worst_m_s"] for leg in legs)}


def velocity_body_figures(plan: dict, track: Track) -> dict:
    """From VELOCITY_SETTLE_S after the setpoint to its end: the speed along the path
    (horizontal) against the commanded one, the velocity in the body's forward/right axes
    (by the heading) against the command, the vertical velocity, and the yaw rate."""
    leg = plan["leg"]
    idx = _window(track, leg["t0"] + VELOCITY_SETTLE_S, leg["t1"], "the body-frame leg")
    fwd_cmd, right_cmd, down_cmd = leg["forward_m_s"], leg["right_m_s"], leg["down_m_s"]
    rate_cmd = leg["yawspeed_deg_s"]
    speed_cmd = math.hypot(fwd_cmd, right_cmd)
    speeds, body_err, rate_err, rates = [], [], [], []
    for i in idx:
        vn, ve, psi = track.vn[i], track.ve[i], track.yaw[i]
        fwd = vn * math.cos(psi) + ve * math.sin(psi)
        right = -vn * math.sin(psi) + ve * math.cos(psi)
        speeds.append(math.hypot(vn, ve))
        body_err.append(math.dist((fwd, right, track.vd[i]), (fwd_cmd, right_cmd, down_cmd)))
        r = math.degrees(track.yaw_rate(i, leg["t1"]))
        if math.isfinite(r):
            rates.append(r)
            rate_err.append(abs(r - rate_cmd))
    i0, i1 = idx[0], idx[-1]
    turned = 0.0
    for a, b in zip(idx, idx[1:]):
        turned += wrap_pi(track.yaw[b] - track.yaw[a])
    span = track.t[i1] - track.t[i0]
    return {
        "speed_mean_m_s": sum(speeds) / len(speeds),
        "speed_worst_error_m_s": max(abs(s - speed_cmd) for s in speeds),
        "body_velocity_worst_error_m_s": max(body_err),
        "yaw_rate_mean_deg_s": math.degrees(turned) / span if span > 0 else math.nan,
        "yaw_rate_worst_error_deg_s": max(rate_err) if rate_err else math.nan,
        "height_change_m": track.d[i0] - track.d[i1],
    }


def position_velocity_figures(plan: dict, track: Track) -> dict:
    """The line p(t) = start + direction * speed * (t - t0): from VELOCITY_SETTLE_S after
    t0 to the end of the motion, the along-track error (signed: + ahead of the setpoint),
    the horizontal cross-track error, the height error and the velocity error."""
    line = plan["line"]
    t0, t1, speed = line["t0"], line["t1"], line["speed_m_s"]
    un, ue = line["direction"]
    n0, e0, d0 = line["start"]
    idx = _window(track, t0 + VELOCITY_SETTLE_S, t1, "the line")
    along, cross, height, vel = [], [], [], []
    for i in idx:
        s = speed * (track.t[i] - t0)
        dn, de = track.n[i] - (n0 + un * s), track.e[i] - (e0 + ue * s)
        along.append(dn * un + de * ue)
        cross.append(abs(-dn * ue + de * un))
        height.append(abs(track.d[i] - d0))
        vel.append(math.dist((track.vn[i], track.ve[i], track.vd[i]),
                             (un * speed, ue * speed, 0.0)))
    return {
        "along_worst_m": max(along, key=abs),
        "along_mean_m": sum(along) / len(along),
        "cross_worst_m": max(cross),
        "height_worst_m": max(height),
        "velocity_worst_m_s": max(vel),
        "velocity_rms_m_s": _rms(vel),
    }


def attitude_figures(plan: dict, track: Track) -> dict:
    """Per step, from ATTITUDE_SETTLE_S after it to its end: the worst roll and pitch error
    (deg), the worst yaw error; over all steps, the change of height and the drift."""
    steps = []
    for s in plan["steps"]:
        idx = _window(track, s["t0"] + ATTITUDE_SETTLE_S, s["t1"], "an attitude step")
        roll = max(abs(math.degrees(track.roll[i]) - s["roll_deg"]) for i in idx)
        pitch = max(abs(math.degrees(track.pitch[i]) - s["pitch_deg"]) for i in idx)
        yaw = max(abs(math.degrees(wrap_pi(track.yaw[i] - math.radians(s["yaw_deg"]))))
                  for i in idx)
        steps.append({"roll_deg": s["roll_deg"], "pitch_deg": s["pitch_deg"],
                      "thrust": s["thrust"], "roll_error_deg": roll,
                      "pitch_error_deg": pitch, "yaw_error_deg": yaw})
    i0, i1 = track.at(plan["steps"][0]["t0"]), track.at(plan["steps"][-1]["t1"])
    return {
        "steps": steps,
        "worst_deg": max(max(s["roll_error_deg"], s["pitch_error_deg"]) for s in steps),
        "height_change_m": track.d[i0] - track.d[i1],
        "drift_m": math.hypot(track.n[i1] - track.n[i0], track.e[i1] - track.e[i0]),
        "speed_at_end_m_s": math.hypot(track.vn[i1], track.ve[i1]),
    }


FIGURES = {
    "position": position_figures,
    "velocity": velocity_figures,
    "velocity_body": velocity_body_figures,
    "position_velocity": position_velocity_figures,
    "attitude": attitude_figures,
}


def figures(flow: str, plan: dict, track: Track) -> dict:
    """The figures of `flow`, flown as `plan`, measured on `track`."""
    return FIGURES[flow](plan, track)


def misses(flow: str, figs: dict) -> list[str]:
    """The issue's bars `figs` (of `flow`) misses, each as a sentence; [] when all are met
    or the flow has none (velocity_body, position_velocity)."""
    out = []

    def over(what: str, value: float, bar: str) -> None:
        if not abs(value) <= BARS[bar]:
            out.append(f"{flow}: {what} {value:.3f} over the bar {BARS[bar]}")

    if flow == "position":
        for h in figs["holds"]:
            over(f"error at {h['setpoint']}", h["error_m"], "position_m")
    elif flow == "velocity":
        for leg in figs["legs"]:
            over(f"velocity error on {leg['velocity']}", leg["worst_m_s"], "velocity_m_s")
    elif flow == "attitude":
        for s in figs["steps"]:
            step = f"roll {s['roll_deg']:+.0f} pitch {s['pitch_deg']:+.0f}"
            over(f"roll error at {step}", s["roll_error_deg"], "attitude_deg")
            over(f"pitch error at {step}", s["pitch_error_deg"], "attitude_deg")
    return out


def describe(flow: str, figs: dict, source: str) -> list[str]:
    """`figs` (of `flow`, measured on `source`: "truth" or "estimate") as lines of text."""
    head = f"{flow} ({source})"
    if flow == "position":
        lines = [f"{head}: error at the end of each hold (bar {BARS['position_m']} m)"]
        lines += [f"  ({h['setpoint'][0]:4.1f}, {h['setpoint'][1]:4.1f}, "
                  f"{h['setpoint'][2]:4.1f}): {h['error_m']:.3f} m" for h in figs["holds"]]
    elif flow == "velocity":
        lines = [f"{head}: velocity error {VELOCITY_SETTLE_S:g} s after each setpoint to its "
                 f"end (bar {BARS['velocity_m_s']} m/s)"]
        lines += [f"  {leg['velocity']}: worst {leg['worst_m_s']:.3f}  rms {leg['rms_m_s']:.3f}"
                  f" m/s  mean ({leg['mean'][0]:.3f}, {leg['mean'][1]:.3f}, "
                  f"{leg['mean'][2]:.3f})" for leg in figs["legs"]]
    elif flow == "velocity_body":
        lines = [f"{head}: after {VELOCITY_SETTLE_S:g} s: speed along the path mean "
                 f"{figs['speed_mean_m_s']:.3f} m/s, worst error "
                 f"{figs['speed_worst_error_m_s']:.3f} m/s; body velocity worst error "
                 f"{figs['body_velocity_worst_error_m_s']:.3f} m/s; yaw rate mean "
                 f"{figs['yaw_rate_mean_deg_s']:.2f} deg/s, worst error "
                 f"{figs['yaw_rate_worst_error_deg_s']:.2f} deg/s; height change "
                 f"{figs['height_change_m']:+.3f} m"]
    elif flow == "position_velocity":
        lines = [f"{head}: after {VELOCITY_SETTLE_S:g} s: along-track worst "
                 f"{figs['along_worst_m']:+.3f} m (mean {figs['along_mean_m']:+.3f}), "
                 f"cross-track worst {figs['cross_worst_m']:.3f} m, height worst "
                 f"{figs['height_worst_m']:.3f} m; velocity error worst "
                 f"{figs['velocity_worst_m_s']:.3f} m/s, rms {figs['velocity_rms_m_s']:.3f}"]
    elif flow == "attitude":
        lines = [f"{head}: worst error {ATTITUDE_SETTLE_S:g} s after each step to its end "
                 f"(bar {BARS['attitude_deg']} deg); height change "
                 f"{figs['height_change_m']:+.3f} m, drift {figs['drift_m']:.2f} m, "
                 f"{figs['speed_at_end_m_s']:.2f} m/s at the end"]
        lines += [f"  roll {s['roll_deg']:+5.1f} pitch {s['pitch_deg']:+5.1f} thrust "
                  f"{s['thrust']:.3f}: roll {s['roll_error_deg']:.2f}  pitch "
                  f"{s['pitch_error_deg']:.2f}  yaw {s['yaw_error_deg']:.2f} deg"
                  for s in figs["steps"]]
    else:
        raise ValueError(flow)
    return lines


# --- what both scripts do with the figures ---------------------------------------------------

def result(flow: str, plan: dict, estimate: Track, truth: Track | None, log=print,
           texts=()) -> dict:
    """A flown flow: its `plan`, its figures on the `estimate` and on the `truth` (None
    without a truth log; it must reach plan["t_end"]), the bars missed (`misses`, on the
    truth if there is one, else on the estimate) and the autopilot's STATUSTEXTs during it
    (`texts`, (vehicle time, text)). The figures are logged."""
    out = {"flow": flow, "plan": plan, "estimate": figures(flow, plan, estimate),
           "truth": figures(flow, plan, truth) if truth is not None else None,
           "texts": list(texts)}
    for source in ("truth", "estimate"):
        if out[source] is not None:
            for line in describe(flow, out[source], source):
                log(line)
    out["misses"] = misses(flow, out["truth"] if truth is not None else out["estimate"])
    return out


def summary(results: dict, log=print) -> None:
    """One line per flow of `results` ({flow: result}): the bars met or missed."""
    for flow, r in results.items():
        source = "truth" if r["truth"] is not None else "estimate"
        if r["misses"]:
            log(f"{flow}: MISSED on the {source}: " + "; ".join(r["misses"]))
        elif flow in BARRED:
            log(f"{flow}: every bar met on the {source}")
        else:
            log(f"{flow}: figures only on the {source} (the issue sets no bar)")


def selected(flow: str) -> tuple[str, ...]:
    """The flows of a --flow value ("all" or one of FLOWS)."""
    return FLOWS if flow == "all" else (flow,)


def add_arguments(ap) -> None:
    """The options offboard.py and offboard_classic.py share (argparse)."""
    ap.add_argument("--flow", choices=(*FLOWS, "all"), default="all",
                    help="which of MAVSDK's offboard examples to fly (default %(default)s)")
    ap.add_argument("--one-flight", action="store_true",
                    help="fly the flows in one flight (one take-off, one landing)")
    ap.add_argument("--sim-log", metavar="FILE", default=None,
                    help="the truth log of `sitl up --sim-log FILE`: figures on the truth too")
    ap.add_argument("--alt", type=float, default=5.0, help="height of the flows, m")
    ap.add_argument("--side", type=float, default=5.0, help="side of the position square, m")
    ap.add_argument("--timeout", type=float, default=300.0, help="wall seconds per wait")
    ap.add_argument("--json", action="store_true", help="print the results as one JSON line")
