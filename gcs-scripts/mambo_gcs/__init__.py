"""What the ground-station scripts of gcs-scripts/ share, as an installable package.

Install it into the project's virtual environment with `pip install -e gcs-scripts`
(tests/run-all.sh does). Modules:

- `geo`: home position and local NED <-> WGS84 conversion (the autopilot's projection);
- `paper_flights`: the paper's §4.3 orbit and square, independent of any client library;
- `pymavlink_link`: `connect()` to the autopilot with pymavlink (a context manager);
- `mission`: mission files (QGC WPL 110, .plan) and the MAVLink mission protocol;
- `mavsdk_link`: MAVSDK 4.1's native binding (`from mavsdk import Mavsdk, Configuration`);
- `classic_link`: the classic asyncio MAVSDK-Python API (`System()`, pip `mavsdk-grpc`);
- `paper_report`: run `sitl paper --json` and compare with the paper's Table 2;
- `offboard_flows`: the five Offboard flows' plans, bars and figures (truth or estimate);
- `truth`: the simulator's truth log (`sitl up --sim-log FILE`) and the manual-control
  flight's figures on it.
"""
