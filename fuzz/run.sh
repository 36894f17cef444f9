#!/usr/bin/env bash
# Runs every cargo-fuzz target for SECONDS each (default 60) and fails on a crash or a
# stall. Usage: bash fuzz/run.sh [SECONDS] [TARGET...]
#
# - Only the stable toolchain is installed: cargo-fuzz needs nightly flags (-Z, sanitizer
#   coverage), so RUSTC_BOOTSTRAP=1 lets stable accept them.
# - FUZZ_SANITIZER=address|none (default: address; `none` runs about twice as fast and
#   still catches every panic, overflow and stall: the targets are safe Rust).
# - Watchdog: -timeout=2 makes one input that runs longer than 2 s a failure (a stall),
#   -rss_limit_mb=2048 one that grows memory without bound; both exit non-zero.
# - The committed seeds (fuzz/corpus/<target>) are read; new inputs go to
#   fuzz/work/corpus/<target> (ignored by git), crashes to fuzz/artifacts/<target>/, logs to
#   fuzz/work/logs/<target>.log.
set -euo pipefail

secs=${1:-60}
shift || true
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
    targets=(gcs_receive sim_link mission_validate)
fi
here=$(cd "$(dirname "$0")" && pwd)
cd "$here"
export RUSTC_BOOTSTRAP=1
sanitizer=${FUZZ_SANITIZER:-address}

cargo fuzz build -s "$sanitizer"

mkdir -p work/logs
failed=()
for t in "${targets[@]}"; do
    mkdir -p "work/corpus/$t" "artifacts/$t"
    echo "== $t: ${secs} s"
    set +e
    cargo fuzz run -s "$sanitizer" "$t" "work/corpus/$t" "corpus/$t" -- \
        -max_total_time="$secs" -timeout=2 -rss_limit_mb=2048 -max_len=4096 \
        -print_final_stats=1 >"work/logs/$t.log" 2>&1
    status=$?
    set -e
    # The last status line and the final statistics.
    grep -E '^#[0-9]+' "work/logs/$t.log" | tail -1 || true
    grep -E '^stat::(number_of_executed_units|average_exec_per_sec|new_units_added|peak_rss_mb)' \
        "work/logs/$t.log" || true
    if [ $status -ne 0 ]; then
        echo "!! $t failed (exit $status): see fuzz/work/logs/$t.log and fuzz/artifacts/$t/"
        grep -E 'panicked at|ERROR: libFuzzer|SUMMARY' "work/logs/$t.log" | head -5 || true
        failed+=("$t")
    fi
done
if [ ${#failed[@]} -ne 0 ]; then
    echo "fuzzing failed: ${failed[*]}"
    exit 1
fi
echo "fuzzing passed: ${targets[*]}"
