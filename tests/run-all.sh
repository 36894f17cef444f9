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
echo "== cargo check of the fuzz targets (their own workspace; fuzz/run.sh runs them)"
RUSTC_BOOTSTRAP=1 cargo check --manifest-path fuzz/Cargo.toml --bins --examples
echo "== cargo build --release (binaries used by the Python tests)"
cargo build --workspace --release --bins
echo "== cargo test"
cargo test --workspace

echo "== Python tests (gcs-scripts)"
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
# The ground station (pymavlink, MAVSDK 4.1, the classic mavsdk-grpc API, MAVProxy, pytest),
# the RotorPy peer benchmark's requirements, and the scripts' shared package mambo_gcs
# (editable: gcs-scripts/mambo_gcs is what the venv imports).
.venv/bin/python -m pip install --quiet --disable-pip-version-check \
  -r gcs-scripts/requirements.txt -r gcs-scripts/requirements-bench.txt -e gcs-scripts
# Each test starts its own `sitl up` (instances 40+, --speed max; flights at --speed 5) and
# stops it with SIGINT; the whole Python suite takes about 9 min on 2 cores (both MAVSDK
# APIs, their Offboard and manual-control flows, the RotorPy peer and the 3-vehicle flight
# included).
SITL_BIN="$PWD/target/release/sitl" .venv/bin/python -m pytest gcs-scripts/tests -q -p no:cacheprovider
