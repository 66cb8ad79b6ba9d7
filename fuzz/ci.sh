#!/usr/bin/env bash
# CI's fuzz block: installs cargo-fuzz from crates.io when it is missing, builds every
# fuzz target with nightly + AddressSanitizer + debug assertions (`cargo fuzz build -a`),
# and runs each for FUZZ_SECONDS (default 12, about a minute for the five) on its seed
# corpus. Exits non-zero on the first crash; the crashing input is left in
# fuzz/artifacts/<target>/. Without a nightly toolchain it builds the same targets with
# cargo-fuzz's coverage flags on the default toolchain, without the sanitizer.
# See docs/reliability.md §2.
set -euo pipefail
cd "$(dirname "$0")"
secs=${FUZZ_SECONDS:-12}
t0=$(date +%s)
host=$(rustc -vV | sed -n 's/^host: //p')
targets=$(sed -n 's/^name = "\(.*\)"/\1/p' Cargo.toml | grep -v '^snowline-fuzz$')

if rustup run nightly rustc --version >/dev/null 2>&1; then
  if ! cargo fuzz --version >/dev/null 2>&1; then
    echo "fuzz: installing cargo-fuzz from crates.io"
    cargo install --locked cargo-fuzz --version '^0.13'
    echo "fuzz: cargo-fuzz installed in $(( $(date +%s) - t0 )) s"
  fi
  cargo fuzz --version
  t1=$(date +%s)
  cargo +nightly fuzz build -a
  echo "fuzz: build (nightly, ASan, debug assertions) took $(( $(date +%s) - t1 )) s"
else
  echo "fuzz: no nightly toolchain; coverage-guided without a sanitizer"
  flags="-Cpasses=sancov-module -Cllvm-args=-sanitizer-coverage-level=4"
  flags+=" -Cllvm-args=-sanitizer-coverage-inline-8bit-counters"
  flags+=" -Cllvm-args=-sanitizer-coverage-pc-table"
  flags+=" -Cllvm-args=-sanitizer-coverage-trace-compares"
  flags+=" --cfg fuzzing -Cdebug-assertions"
  t1=$(date +%s)
  RUSTFLAGS="$flags" cargo build --release --locked --target "$host" --bins
  echo "fuzz: build took $(( $(date +%s) - t1 )) s"
fi

for t in $targets; do
  mkdir -p "corpus/$t" "artifacts/$t"
  echo "fuzz: $t for ${secs}s"
  set +e
  # The binary cargo-fuzz built, run directly: the same as `cargo fuzz run $t -a`.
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
echo "fuzz: all targets ran without a crash; the block took $(( $(date +%s) - t0 )) s"
