"""A QGroundControl .plan with the items PX4 plans carry (config/missions/px4_items.plan:
take-off, waypoints, CONDITION_YAW, DO_JUMP x2, IMAGE_START_CAPTURE, DO_SET_ROI_LOCATION, a
held waypoint, LOITER_TIME, DO_SET_ROI_NONE, RTL), imported and uploaded with MAVSDK's
`mission_raw.import_qgroundcontrol_mission` in the classic API (fly_plan_classic.py) and
flown to its end against `sitl up --sim-log`, judged on the simulator's truth: the loop
flown three times (once and two jumps), the heading the CONDITION_YAW set, the ROI faced at
the held waypoint, the loiter's time, and the landing at home."""

from __future__ import annotations

import math
import os

import pytest

import fly_plan_classic
from conftest import fly_classic
from mambo_gcs.offboard_flows import TruthLog

SPEED = "max"
NEAR_M = 0.25       # "at" a waypoint on the truth, m
HEADING_DEG = 6.0   # heading bar on the truth, deg


def _fly_plan(tmp_path_factory, name: str, plan: str):
    """Fly `plan` with fly_plan_classic against `sitl up --sim-log`: its result and the
    truth log."""
    tmp = tmp_path_factory.mktemp(name)
    truth = os.path.join(str(tmp), "truth.csv")
    out = fly_classic(
        tmp, SPEED,
        lambda drone, log: fly_plan_classic.fly(drone, plan, timeout=120, log=log),
        extra_args=("--sim-log", truth))
    log = TruthLog(truth)
    log.update()
    return out, log


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    return _fly_plan(tmp_path_factory, "px4-plan", fly_plan_classic.DEFAULT_PLAN)


def _visits(log: TruthLog, n: float, e: float) -> list[int]:
    """The first row of each separate stay within NEAR_M of (n, e)."""
    starts, inside = [], False
    for k in range(len(log)):
        near = math.hypot(log.n[k] - n, log.e[k] - e) <= NEAR_M
        if near and not inside:
            starts.append(k)
        inside = near
    return starts


def _heading_off_deg(yaw_rad: float, want_deg: float) -> float:
    d = math.degrees(yaw_rad) - want_deg
    return abs((d + 180.0) % 360.0 - 180.0)


def test_the_plan_is_flown_to_its_end_and_lands_at_home(flown):
    out, log = flown
    assert out["items"] == 12
    assert out["progress"] == (12, 12)
    assert out["is_mission_finished"] is True
    assert math.hypot(log.n[-1], log.e[-1]) < 0.3, (log.n[-1], log.e[-1])
    assert -log.d[-1] < 0.05
    # The camera item is said and flown past; each jump is said.
    assert "item 6: no camera on the Mambo, skipped" in out["texts"]
    # The turns leave the APID yaw law adapting (no gain driven to its bound).
    assert not [t for t in out["texts"] if "gains at bound" in t], out["texts"]
    assert [t for t in out["texts"] if t.startswith("mission: jump")] == [
        "mission: jump to 3, 1 of 2", "mission: jump to 3, 2 of 2"]


def test_the_jump_flies_the_loop_three_times(flown):
    _, log = flown
    # The loop's second corner (0 m N, 1 m E) is reached once, then after each of 2 jumps.
    assert len(_visits(log, 0.0, 1.0)) == 3


def test_condition_yaw_turns_to_90_degrees_and_the_heading_is_kept_on_the_loop(flown):
    _, log = flown
    first_corner = _visits(log, 1.0, 1.0)[0]
    off = _heading_off_deg(log.yaw[first_corner], 90.0)
    assert off < HEADING_DEG, f"heading {math.degrees(log.yaw[first_corner]):.1f} deg"


def test_the_roi_is_faced_at_the_held_waypoint_and_over_the_loiter(flown):
    _, log = flown
    held = _visits(log, 0.0, -1.0)[-1]
    t = log.t[held] + 1.5     # 1.5 s into its 2 s hold
    k = log.at(t)
    want = math.degrees(math.atan2(0.0 - log.e[k], 3.0 - log.n[k]))
    assert _heading_off_deg(log.yaw[k], want) < HEADING_DEG, (math.degrees(log.yaw[k]), want)
    # LOITER_TIME 3 s over home, facing the ROI (north).
    over_home = [k for k in range(held, len(log))
                 if math.hypot(log.n[k], log.e[k]) < NEAR_M and -log.d[k] > 1.3]
    assert over_home, "never over home at 1.5 m"
    stay_s = log.t[over_home[-1]] - log.t[over_home[0]]
    assert stay_s >= 3.0, f"over home for {stay_s:.1f} s"
    mid = over_home[len(over_home) // 2]
    assert _heading_off_deg(log.yaw[mid], 0.0) < HEADING_DEG


# --- config/missions/px4_landing.plan: fence, rally, spline, payload items, land start ----------

LANDING_PLAN = os.path.join(os.path.dirname(fly_plan_classic.DEFAULT_PLAN), "px4_landing.plan")


@pytest.fixture(scope="module")
def landing(tmp_path_factory):
    return _fly_plan(tmp_path_factory, "px4-landing", LANDING_PLAN)


def test_the_landing_plan_with_its_fence_and_rally_point_is_flown_to_its_landing(landing):
    out, log = landing
    assert (out["items"], out["fence_items"], out["rally_items"]) == (9, 5, 1)
    assert out["progress"] == (9, 9) and out["is_mission_finished"] is True
    for said in ("item 2: no gimbal on the Mambo, skipped",
                 "item 3: no gripper on the Mambo, skipped"):
        assert said in out["texts"], out["texts"]
    # Through the spline waypoint and the land start's approach, down at the LAND point.
    assert _visits(log, 1.5, 0.0) and _visits(log, 0.0, 2.0)
    assert math.hypot(log.n[-1], log.e[-1] - 2.5) < 0.3, (log.n[-1], log.e[-1])
    assert -log.d[-1] < 0.05
    # CONDITION_DELAY: 2 s at the spline waypoint before the leg on.
    stay = [k for k in range(len(log)) if math.hypot(log.n[k] - 1.5, log.e[k]) < 0.1]
    assert log.t[stay[-1]] - log.t[stay[0]] >= 2.0
