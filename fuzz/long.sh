#!/usr/bin/env bash
# A long fuzz run of one target, niced, for docs/reliability.md §2 "Long runs":
#   bash fuzz/long.sh TARGET [SECONDS]      (default 1800)
# Builds with `cargo fuzz build -a` (nightly, ASan, debug assertions) unless the binary
# is there, runs it for SECONDS of wall time on corpus/TARGET + seeds/TARGET with one
# process, and prints the figures: executions, corpus size, coverage, peak RSS, crashes.
# The log is fuzz/artifacts/TARGET/long.log; a crash leaves its input beside it.
set -euo pipefail
cd "$(dirname "$0")"
t=${1:?target}
secs=${2:-1800}
host=$(rustc -vV | sed -n 's/^host: //p')
bin=${FUZZ_BIN:-"./target/$host/release/$t"}
[ -x "$bin" ] || nice -n 19 cargo +nightly fuzz build -a "$t"
mkdir -p "corpus/$t" "artifacts/$t"
log="artifacts/$t/long.log"
echo "commit $(git rev-parse HEAD) $(git status --porcelain -- ../core ../host | wc -l) files changed; start $(date -u +%FT%TZ); load $(cut -d' ' -f1-3 /proc/loadavg)" >"$log"
set +e
nice -n 19 "$bin" -max_total_time="$secs" -timeout=20 -rss_limit_mb=4096 -print_final_stats=1 \
  -artifact_prefix="artifacts/$t/" "corpus/$t" "seeds/$t" >>"$log" 2>&1
rc=$?
set -e
echo "end $(date -u +%FT%TZ); exit $rc; load $(cut -d' ' -f1-3 /proc/loadavg)" >>"$log"
last=$(grep -E '^#[0-9]+' "$log" | tail -n 1)
echo "$t: exit $rc; last status: $last"
grep -E '^stat::' "$log" || true
echo "corpus/$t: $(ls "corpus/$t" | wc -l) inputs, $(du -sb "corpus/$t" | cut -f1) bytes"
ls "artifacts/$t" | grep -E '^(crash|leak|timeout|oom|slow-unit)-' || echo "no crash, leak, timeout or oom inputs"
exit $rc
