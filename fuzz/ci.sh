#!/usr/bin/env bash
# Builds every fuzz target and runs each for FUZZ_SECONDS (default 12) on its seed
# corpus. Uses nightly + AddressSanitizer when a nightly toolchain is installed, and
# otherwise the default toolchain with coverage instrumentation only (same flags as
# `cargo fuzz build -a`, without needing cargo-fuzz). Exits non-zero on the first crash;
# the crashing input is left in fuzz/artifacts/<target>/. See docs/reliability.md.
set -euo pipefail
cd "$(dirname "$0")"
secs=${FUZZ_SECONDS:-12}
flags="-Cpasses=sancov-module -Cllvm-args=-sanitizer-coverage-level=4"
flags+=" -Cllvm-args=-sanitizer-coverage-inline-8bit-counters"
flags+=" -Cllvm-args=-sanitizer-coverage-pc-table"
flags+=" -Cllvm-args=-sanitizer-coverage-trace-compares"
flags+=" --cfg fuzzing -Cdebug-assertions"
tc=()
if rustup run nightly rustc --version >/dev/null 2>&1; then
  tc=(+nightly)
  flags+=" -Zsanitizer=address"
  echo "fuzz: nightly with AddressSanitizer"
else
  echo "fuzz: no nightly toolchain; coverage-guided without a sanitizer"
fi
host=$(rustc -vV | sed -n 's/^host: //p')
t0=$(date +%s)
RUSTFLAGS="$flags" cargo "${tc[@]}" build --release --locked --target "$host" --bins
echo "fuzz: build took $(( $(date +%s) - t0 )) s"
targets=$(sed -n 's/^name = "\(.*\)"/\1/p' Cargo.toml | grep -v '^snowline-fuzz$')
for t in $targets; do
  mkdir -p "corpus/$t" "artifacts/$t"
  echo "fuzz: $t for ${secs}s"
  set +e
  "./target/$host/release/$t" -max_total_time="$secs" -timeout=20 -rss_limit_mb=4096 \
    -print_final_stats=1 -artifact_prefix="artifacts/$t/" "corpus/$t" "seeds/$t" \
    >"artifacts/$t/log" 2>&1
  rc=$?
  set -e
  grep -E '^(stat::number_of_executed_units|stat::peak_rss_mb|#[0-9]+ +DONE)' "artifacts/$t/log" || true
  if [ "$rc" -ne 0 ]; then
    tail -n 40 "artifacts/$t/log"
    echo "fuzz: $t FAILED (input in fuzz/artifacts/$t/)"
    exit 1
  fi
done
echo "fuzz: all targets ran without a crash"
