"""The simulator's truth (`sitl up --sim-log FILE`) and the figures of a manual-control
flight read from it.

The log is a CSV written by the simulator, one row per 5 ms physics step: `time_us` (the
simulator's clock, which is the autopilot's in lockstep, so a MAVLink `time_boot_ms` or a
MAVSDK `timestamp_us` of the same flight points at the same rows), position `pos_n_m`,
`pos_e_m`, `pos_d_m` (NED about home, m) and velocity `vel_n_m_s`, `vel_e_m_s`, `vel_d_m_s`.
The simulator buffers it: read it after `sitl up` has stopped.

`manual_control_figures(truth, phases)` turns the phase times that manual_control.py and
manual_control_classic.py return (vehicle time, µs) into the figures their tests judge.
"""

from __future__ import annotations

import bisect
import math

from mambo_gcs.offboard_flows import TruthLog


class Truth:
    """The truth log: time (s), north, east (m), height above home (m, = -d), and the
    velocity north, east, up (m/s)."""

    def __init__(self, path: str | None):
        self.path = path
        self.t: list[float] = []
        self.n: list[float] = []
        self.e: list[float] = []
        self.h: list[float] = []
        self.vn: list[float] = []
        self.ve: list[float] = []
        self.vu: list[float] = []
        if path is None:
            return
        # The log's reader is offboard_flows' (complete rows only, a last line cut short
        # is left out); here heights and upward velocities.
        log = TruthLog(path)
        log.update()
        self.t, self.n, self.e, self.vn, self.ve = log.t, log.n, log.e, log.vn, log.ve
        self.h = [-d for d in log.d]
        self.vu = [-vd for vd in log.vd]
        if not self.t:
            raise ValueError(f"empty truth log {path}")

    @classmethod
    def from_samples(cls, rows) -> "Truth":
        """The same from samples (t s, north, east, height, v north, v east, v up), e.g. a
        client's track of the vehicle's estimate, in time order."""
        t = cls(None)
        for row in rows:
            for column, x in zip((t.t, t.n, t.e, t.h, t.vn, t.ve, t.vu), row):
                column.append(float(x))
        if not t.t:
            raise ValueError("no samples")
        return t

    def __len__(self) -> int:
        return len(self.t)

    def indices(self, t0: float, t1: float) -> range:
        """Rows with t0 <= t <= t1, times in s (the log is in time order)."""
        return range(bisect.bisect_left(self.t, t0), bisect.bisect_right(self.t, t1))

    def at(self, t: float) -> int:
        """The first row at or after `t` s (the last row if none)."""
        return min(bisect.bisect_left(self.t, t), len(self.t) - 1)

    def speed(self, k: int) -> float:
        """Horizontal speed of row k, m/s."""
        return math.hypot(self.vn[k], self.ve[k])

    def horizontal(self, k: int, j: int) -> float:
        """Horizontal distance between rows k and j, m."""
        return math.hypot(self.n[k] - self.n[j], self.e[k] - self.e[j])


def manual_control_figures(truth: Truth, phases: dict, speed_limit_m_s: float,
                           accel_m_s2: float = 1.0, stopped_m_s: float = 0.1,
                           min_rows: int = 100) -> dict:
    """The truth figures of a manual-control flight (manual_control.py's flow).

    `phases` holds vehicle times in µs: `centred` (start, end) of the centred hold in
    Position mode, `forward` (start, end) of full forward stick, `released` (start, end)
    of the centred sticks after it. Each phase needs `min_rows` rows (a 5 ms truth log
    has 200 a second; a client's 20 Hz track fewer).
    Returns
      centred: max horizontal and vertical drift from where the hold began, m;
      forward: peak and mean horizontal speed over the whole phase, and the mean from
        `speed_limit_m_s / accel_m_s2` s after its start (the speed reached), m/s;
      brake: distance flown from the release until the horizontal speed is first below
        `stopped_m_s`, the time that took, and whether it stayed below it to the phase's
        end; also the largest speed in the last second of the phase;
      the last row: its horizontal distance from home and height, m (a truth log that
        runs to the landing: where it landed); the peak height.
    """
    out: dict = {}
    c0, c1 = (x * 1e-6 for x in phases["centred"])
    rows = truth.indices(c0, c1)
    if len(rows) < min_rows:
        raise ValueError(f"{len(rows)} truth rows in the centred hold {c0:.2f}..{c1:.2f} s")
    k0 = rows[0]
    out["centred_s"] = truth.t[rows[-1]] - truth.t[k0]
    out["centred_h_drift_m"] = max(truth.horizontal(k, k0) for k in rows)
    out["centred_v_drift_m"] = max(abs(truth.h[k] - truth.h[k0]) for k in rows)
    out["centred_height_m"] = truth.h[k0]

    f0, f1 = (x * 1e-6 for x in phases["forward"])
    rows = truth.indices(f0, f1)
    if len(rows) < min_rows:
        raise ValueError(f"{len(rows)} truth rows in the forward leg {f0:.2f}..{f1:.2f} s")
    speeds = [truth.speed(k) for k in rows]
    out["forward_s"] = truth.t[rows[-1]] - truth.t[rows[0]]
    out["forward_peak_m_s"] = max(speeds)
    out["forward_mean_m_s"] = sum(speeds) / len(speeds)
    ramp_s = speed_limit_m_s / accel_m_s2
    cruise = [truth.speed(k) for k in truth.indices(f0 + ramp_s, f1)]
    out["forward_ramp_s"] = ramp_s
    out["forward_cruise_mean_m_s"] = sum(cruise) / len(cruise) if cruise else float("nan")
    out["forward_distance_m"] = truth.horizontal(rows[-1], rows[0])
    # Heading of the leg (deg from north): forward is along the vehicle's heading.
    out["forward_track_deg"] = math.degrees(math.atan2(
        truth.e[rows[-1]] - truth.e[rows[0]], truth.n[rows[-1]] - truth.n[rows[0]]))

    r0, r1 = (x * 1e-6 for x in phases["released"])
    rows = truth.indices(r0, r1)
    if len(rows) < min_rows:
        raise ValueError(f"{len(rows)} truth rows after the release {r0:.2f}..{r1:.2f} s")
    k0 = rows[0]
    stop = next((k for k in rows if truth.speed(k) < stopped_m_s), None)
    out["release_speed_m_s"] = truth.speed(k0)
    if stop is None:
        out["brake_distance_m"] = truth.horizontal(rows[-1], k0)
        out["brake_time_s"] = float("inf")
        out["stayed_stopped"] = False
    else:
        out["brake_distance_m"] = truth.horizontal(stop, k0)
        out["brake_time_s"] = truth.t[stop] - truth.t[k0]
        out["stayed_stopped"] = all(truth.speed(k) < stopped_m_s for k in range(stop, rows.stop))
    # Where it came to rest, against the point of the first stop (creep or pull-back).
    last = truth.indices(r1 - 1.0, r1)
    out["release_last_s_peak_m_s"] = max((truth.speed(k) for k in last), default=math.nan)
    out["release_creep_m"] = (truth.horizontal(rows[-1], stop) if stop is not None
                              else float("nan"))
    out["final_home_distance_m"] = math.hypot(truth.n[-1], truth.e[-1])
    out["final_height_m"] = truth.h[-1]
    out["peak_height_m"] = max(truth.h)
    return out


def manual_control_report(out: dict, which: str) -> list[str]:
    """Lines that say the figures `out[which]` of a manual-control flight (`which` is
    "estimate", the script's own, or "truth", which a test adds), and its loss timing."""
    f, lim = out[which], out["speed_limit_m_s"]
    lines = [
        f"{which}: centred {f['centred_s']:.1f} s: drift {f['centred_h_drift_m']:.3f} m "
        f"horizontal, {f['centred_v_drift_m']:.3f} m vertical at {f['centred_height_m']:.2f} m",
        f"{which}: forward {f['forward_s']:.1f} s: peak {f['forward_peak_m_s']:.3f} m/s "
        f"({f['forward_peak_m_s'] / lim:.1%} of {lim:g}), mean {f['forward_mean_m_s']:.3f} m/s; "
        f"from {f['forward_ramp_s']:.1f} s on {f['forward_cruise_mean_m_s']:.3f} m/s "
        f"({f['forward_cruise_mean_m_s'] / lim:.1%}); {f['forward_distance_m']:.2f} m "
        f"at {f['forward_track_deg']:.1f} deg",
        f"{which}: released at {f['release_speed_m_s']:.3f} m/s: below 0.1 m/s after "
        f"{f['brake_time_s']:.2f} s and {f['brake_distance_m']:.3f} m; stayed below "
        f"{f['stayed_stopped']}, moved {f['release_creep_m']:.3f} m after, peak "
        f"{f['release_last_s_peak_m_s']:.3f} m/s in the last second",
    ]
    if which == "truth":
        lines.append(f"truth: landed {f['final_home_distance_m']:.3f} m from home, height "
                     f"{f['final_height_m']:.3f} m; peak height {f['peak_height_m']:.3f} m")
    if "loss" in out:
        lo = out["loss"]
        lines.append(f"loss: {lo['text']!r} {lo['text_after_s']:.3f} s after the last input, "
                     f"{lo['mode']} after {lo['mode_after_s']:.3f} s (vehicle time; "
                     f"{lo['wall_s']:.3f} s wall)")
    return lines
