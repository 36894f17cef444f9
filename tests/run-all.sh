#!/usr/bin/env bash
# Every test of the project, Rust and Python, from a fresh clone. `.ci/run` calls this.
#   bash tests/run-all.sh
# It checks formatting and lints, builds the release binaries, runs the Rust tests, creates
# the Python virtual environment in .venv (first run only) and runs the Python tests.
set -euo pipefail
cd "$(dirname "$0")/.."

echo "== cargo fmt --check"
cargo fmt --all -- --check
echo "== cargo clippy --all-targets -- -D warnings"
cargo clippy --workspace --all-targets -- -D warnings
echo "== fuzz targets, 10 s each (their own workspace: stable toolchain, coverage, no sanitizer)"
RUSTC_BOOTSTRAP=1 cargo check --manifest-path fuzz/Cargo.toml --examples
FUZZ_SANITIZER=none FUZZ_PROFILE=smoke bash fuzz/run.sh 10
echo "== cargo build --release (binaries used by the Python tests)"
cargo build --workspace --release --bins
# The Rust tests in the release profile: they reuse the release build's dependencies above,
# where the test profile (opt-level 1, debug assertions) builds all of them again: about
# 3 min of the 30-min CI budget on 2 cores. Overflow checks and debug assertions still run
# in the fuzz targets above; `cargo test --workspace` (the test profile) passes as well.
echo "== cargo test --release"
cargo test --workspace --release

echo "== Python tests (gcs-scripts)"
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
# The ground station (pymavlink, MAVSDK 4.1, the classic mavsdk-grpc API, MAVProxy, pytest),
# the RotorPy peer benchmark's requirements, Ray for ray_campaign.py (its pins do not
# conflict with MAVSDK's, so one venv), and the scripts' shared package mambo_gcs
# (editable: gcs-scripts/mambo_gcs is what the venv imports).
.venv/bin/python -m pip install --quiet --disable-pip-version-check \
  -r gcs-scripts/requirements.txt -r gcs-scripts/requirements-bench.txt \
  -r gcs-scripts/requirements-ray.txt -e gcs-scripts
# Each test starts its own `sitl up` (instances 40+ per worker, --speed max; flights at
# --speed 5) and stops it with SIGINT. Two pytest workers (pytest-xdist) share the 2 cores:
# each test claims its own instance and ports. The tests marked `serial` measure wall-clock
# rates (a flood at 1x) and run afterwards, alone. test_ray_campaign.py starts its own
# 2-node Ray cluster (its own ports and temporary folder) and stops it by process id.
export SITL_BIN="$PWD/target/release/sitl"
.venv/bin/python -m pytest gcs-scripts/tests -q -p no:cacheprovider -n 2 -m "not serial"
.venv/bin/python -m pytest gcs-scripts/tests -q -p no:cacheprovider -m serial
