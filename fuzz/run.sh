#!/usr/bin/env bash
# Runs the fuzz targets one after the other on ONE core, each for SECONDS (default 600) or
# 10 M executions, whichever comes first; a crash is kept in artifacts/<target>/ and the target
# goes on for the rest of its time. Logs: logs/<target>.log; summary: logs/summary.tsv.
#   fuzz/run.sh [SECONDS] [TARGET…]
set -u
cd "$(dirname "$0")"
secs=${1:-600}
shift || true
targets=${*:-bvh csv_trajectory csv_points points_gz glb mvnx nymeria_npz motion_npz manifest}
mkdir -p logs
for t in $targets; do
  mkdir -p "work/$t" "artifacts/$t"
  cp -n corpus/"$t"/* seeds/"$t"/* "work/$t/" 2>/dev/null
  CARGO_BUILD_JOBS=1 cargo +nightly fuzz build -O "$t" >>logs/build.log 2>&1 || echo "$t: build failed, running the last binary" >>logs/build.log
  bin=target/x86_64-unknown-linux-gnu/release/$t
  start=$(date +%s); runs=0; crashes=0
  while :; do
    left=$(( secs - ($(date +%s) - start) ))
    [ "$left" -le 5 ] && break
    [ "$runs" -ge 10000000 ] && break
    "$bin" "work/$t" -max_total_time="$left" -runs=$(( 10000000 - runs )) -max_len=8192 -timeout=10 \
      -rss_limit_mb=2048 -print_final_stats=1 -artifact_prefix="artifacts/$t/" >>"logs/$t.log" 2>&1
    rc=$?
    n=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "logs/$t.log" | tail -1 | grep -o '[0-9]*$')
    runs=$(( runs + ${n:-0} ))
    [ "$rc" -eq 0 ] && break
    crashes=$(( crashes + 1 ))
    [ "$crashes" -ge 20 ] && break
  done
  printf '%s\t%s\t%s\t%s\t%s\n' "$t" "$runs" "$(( $(date +%s) - start ))" "$crashes" "$(date -u +%FT%TZ)" >>logs/summary.tsv
done
