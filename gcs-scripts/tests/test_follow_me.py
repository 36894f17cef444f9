"""MAVSDK's Follow Me flow (follow_me_classic.py, the classic asyncio API of mavsdk-grpc)
against `sitl up --speed 2`: set_config writes PX4's FLW_TGT_* parameters, follow_me.start()
engages AUTO.FOLLOW_TARGET, and the vehicle ends 3 m behind the walker at 8 m.

At --speed 2 MAVSDK's 1 Hz FOLLOW_TARGET is a sample every 2 s of vehicle time, inside the
3 s the autopilot waits before it calls the target lost."""

from __future__ import annotations

import math

import follow_me_classic
from conftest import fly_classic
from mambo_gcs.geo import global_to_ned

SPEED = 2.0


def test_follow_me_flies_behind_the_walker_with_the_flw_tgt_parameters(tmp_path):
    out = fly_classic(
        tmp_path, str(int(SPEED)),
        lambda drone, log: follow_me_classic.fly(drone, walk_s=10.0, time_scale=SPEED,
                                                 timeout=90, log=log))
    p = out["params"]
    assert (p["FLW_TGT_HT"], p["FLW_TGT_DST"], p["FLW_TGT_FA"]) == (8.0, 3.0, 180.0)
    assert p["FLW_TGT_ALT_M"] == 0 and abs(p["FLW_TGT_RS"] - 0.1) < 1e-6
    assert out["is_active"] is True and out["is_active_after_stop"] is False
    t_north, t_east = global_to_ned(*out["target_end"])
    v_lat, v_lon, v_alt = out["vehicle_end"]
    v_north, v_east = global_to_ned(v_lat, v_lon)
    north, east = v_north - t_north, v_east - t_east
    # 3 m behind an eastbound walker: west of it (estimate; the flow drifts at 8 m).
    assert math.hypot(north, east + 3.0) < 1.0, (north, east)
    assert abs(v_alt - 8.0) < 0.5, v_alt
