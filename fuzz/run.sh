#!/usr/bin/env bash
# Runs every libFuzzer target for SECONDS each (default 60) and fails on a crash or a
# stall. Usage: bash fuzz/run.sh [SECONDS] [TARGET...]
#
# Two ways to build, chosen by FUZZ_SANITIZER:
# - address (the default, needs `cargo install cargo-fuzz`): cargo-fuzz with
#   AddressSanitizer. Only the stable toolchain is installed and cargo-fuzz needs nightly
#   flags (-Z), so RUSTC_BOOTSTRAP=1 lets stable accept them.
# - none: no sanitizer and no cargo-fuzz: cargo builds the targets itself with the
#   sanitizer-coverage flags cargo-fuzz would pass (stable `-C` flags; `--target` keeps them
#   off build scripts), in FUZZ_PROFILE (default release; the test command uses `smoke`, a
#   quicker build for its 10 s runs). The targets are safe Rust: every panic, integer
#   overflow (overflow checks are on) and stall is still caught. tests/run-all.sh runs this
#   way, 10 s a target.
# Watchdog: -timeout=2 makes one input that runs longer than 2 s a failure (a stall),
# -rss_limit_mb=2048 one that grows memory without bound; both exit non-zero.
# The committed seeds (fuzz/corpus/<target>) are read; new inputs go to
# fuzz/work/corpus/<target> (ignored by git), crashes to fuzz/artifacts/<target>/, logs to
# fuzz/work/logs/<target>.log.
set -euo pipefail

secs=${1:-60}
shift || true
if ! [[ "$secs" =~ ^[0-9]+$ ]]; then
    echo "usage: bash fuzz/run.sh [SECONDS] [TARGET...]" >&2
    exit 2
fi
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
    targets=(gcs_receive sim_link mission_validate)
fi
here=$(cd "$(dirname "$0")" && pwd)
cd "$here"
export RUSTC_BOOTSTRAP=1
sanitizer=${FUZZ_SANITIZER:-address}
libfuzzer_flags=(-max_total_time="$secs" -timeout=2 -rss_limit_mb=2048 -max_len=4096 -print_final_stats=1)

if [ "$sanitizer" = none ]; then
    host=$(rustc -vV | sed -n 's/^host: //p')
    profile=${FUZZ_PROFILE:-release}
    target_dir=${CARGO_TARGET_DIR:-$here/target}
    bin_flags=()
    for t in "${targets[@]}"; do
        bin_flags+=(--bin "$t")
    done
    RUSTFLAGS="--cfg fuzzing -Cpasses=sancov-module -Cllvm-args=-sanitizer-coverage-level=4 \
-Cllvm-args=-sanitizer-coverage-inline-8bit-counters -Cllvm-args=-sanitizer-coverage-pc-table \
-Cllvm-args=-sanitizer-coverage-trace-compares -Cdebug-assertions -Coverflow-checks" \
        cargo build --profile "$profile" --target "$host" --target-dir "$target_dir" "${bin_flags[@]}"
    run_target() {
        "$target_dir/$host/$profile/$1" -artifact_prefix="artifacts/$1/" "work/corpus/$1" "corpus/$1" \
            "${libfuzzer_flags[@]}"
    }
else
    cargo fuzz build -s "$sanitizer"
    run_target() {
        cargo fuzz run -s "$sanitizer" "$1" "work/corpus/$1" "corpus/$1" -- "${libfuzzer_flags[@]}"
    }
fi

mkdir -p work/logs
failed=()
for t in "${targets[@]}"; do
    mkdir -p "work/corpus/$t" "artifacts/$t"
    echo "== $t: ${secs} s"
    set +e
    run_target "$t" >"work/logs/$t.log" 2>&1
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
