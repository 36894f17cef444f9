"""pymavlink alone flies the paper's orbit mission file (fly_mission.py) at --speed max."""

from __future__ import annotations

from conftest import mission_path
import fly_mission
from mambo_gcs import mission as um


def test_pymavlink_flies_the_orbit_file_to_the_end_and_lands(sitl):
    items = um.load_mission(mission_path("orbit.waypoints"))
    lines = []
    seen = fly_mission.fly(sitl.mav, items, timeout=120, log=lines.append)
    # Every item reported reached, in order, the mission complete, then disarmed.
    assert seen["reached"] == list(range(len(items))), lines
    assert seen["complete"] and seen["armed"], seen
    assert "landed and disarmed" in lines[-1]
