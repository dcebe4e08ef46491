#!/usr/bin/env bash
# The README's robustness table: the seed scenario in closed loop (the
# in-process lockstep loop of `cis campaign`, the planner process's MPC)
# against plants with a fixed friction coefficient and an unknown steering
# lag, planned with --robust off (the exact optimum, zero margin) and with
# the robust planner (the default). No noise, so one run per cell.
#
#   bash deploy/robustness-grid.sh [OUT_DIR]
#
# Prints one Markdown table per planner: the worst CG distance outside the
# tube, m (negative: inside), and the true peak slip, deg.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-out/robustness-grid}
mkdir -p "$out"
cargo build --release --quiet -p cis-planner --bin cis
mus=(0.6 0.7 0.8 0.9 1.0)
lags_ms=(0 10 20 50 100)
for mode in off on; do
  echo
  echo "robust $mode: worst CG outside the tube (m) / peak slip (deg)"
  echo
  header="| mu \\ lag |"
  rule="|---|"
  for lag in "${lags_ms[@]}"; do header+=" $lag ms |"; rule+="---|"; done
  echo "$header"
  echo "$rule"
  for mu in "${mus[@]}"; do
    row="| $mu |"
    for lag in "${lags_ms[@]}"; do
      cell="$out/mu$mu-lag$lag-$mode"
      mkdir -p "$cell"
      lag_s=$(awk "BEGIN { print $lag / 1000 }")
      printf '[tire]\nfriction_mu = %s\n[actuator]\nlag_s = %s\n' "$mu" "$lag_s" > "$cell/plant.toml"
      ./target/release/cis campaign --runs 1 --seed 1 --jobs 1 --robust "$mode" \
        --plant-distribution "$cell/plant.toml" --out "$cell" > "$cell/summary.txt" 2>&1 || true
      row+=$(python3 -c '
import json, sys
r = json.loads(open(sys.argv[1]).readline())
m = r["metrics"]
mark = "" if r["passed"] else " **out**"
print(" %+.3f / %.2f%s |" % (m["worst_cg_outside_m"], r["peak_slip_deg"], mark))
' "$cell/runs.jsonl")
    done
    echo "$row"
  done
done
