#!/usr/bin/env bash
# Real time against a plant distribution: the campaign's runs 0..N-1 (their
# plants, sensor noise and tube jitter), each with the three processes in
# real time (the sim paced by the wall clock, the planner's 80 ms deadline).
# Prints one line per run and the totals: deadline misses, the CG verdict,
# and the warm and cold solve times over every cycle.
#
#   bash deploy/realtime-campaign.sh [RUNS] [DISTRIBUTION] [OUT_DIR]
#
# Defaults: 30 runs of deploy/campaign/d1.toml, seed 1, into out/realtime-d1.
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-30}
distribution=${2:-deploy/campaign/d1.toml}
out=${3:-out/realtime-d1}

cargo build --release --quiet -p perception-stub -p planner-node -p vehicle-sim -p cis-planner --bins
bin=target/release
mkdir -p "$out"

pids=()
stop_all() {
  for pid in "${pids[@]}"; do kill -TERM "$pid" 2>/dev/null || true; done
  for pid in "${pids[@]}"; do wait "$pid" 2>/dev/null || true; done
  pids=()
}
trap 'echo "realtime-campaign: interrupted"; stop_all; exit 130' INT TERM
trap 'stop_all' EXIT

for ((run = 0; run < runs; run++)); do
  dir="$out/run-$run"
  mkdir -p "$dir"
  rm -f "$dir/audit.jsonl" "$dir/trajectory.json"
  "$bin/cis" campaign --plant-distribution "$distribution" --seed 1 --only-run "$run" \
    --write-plant "$dir/plant.toml" --out "$dir/replay" > "$dir/replay.txt" 2>&1
  seeds=$(python3 -c '
import json, sys
r = json.load(open(sys.argv[1]))["record"]
print(r["seeds"]["sensor"], r["seeds"]["jitter"], r["plant"]["tube_jitter_m"])
' "$dir/replay/run-$run.json")
  read -r sensor_seed jitter_seed tube_jitter_m <<< "$seeds"
  export CIS_IPC_NAMESPACE="cis-rt-$$-$run"
  "$bin/perception-stub" --edge-jitter "$tube_jitter_m" --jitter-seed "$jitter_seed" \
    2> "$dir/perception.log" &
  pids+=($!)
  "$bin/planner" --audit "$dir/audit.jsonl" 2> "$dir/planner.log" &
  pids+=($!)
  set +e
  "$bin/vehicle-sim" --wait-for planner,perception-stub --run 3 --plant "$dir/plant.toml" \
    --noise-seed "$sensor_seed" --out "$dir/trajectory.json" 2> "$dir/vehicle-sim.log"
  echo "$?" > "$dir/sim-exit"
  set -e
  stop_all
done

python3 - "$out" "$runs" <<'EOF'
import json, math, os, sys

out, runs = sys.argv[1], int(sys.argv[2])

def percentile(values, p):
    # Nearest rank, as `cis audit`.
    if not values:
        return float("nan")
    ordered = sorted(values)
    return ordered[max(0, math.ceil(p / 100 * len(ordered)) - 1)]

warm, cold, cycle_ms = [], [], []
misses = inside = cycles = 0
for run in range(runs):
    d = os.path.join(out, f"run-{run}")
    rows = [json.loads(l) for l in open(os.path.join(d, "audit.jsonl")) if l.strip()]
    run_misses = sum(1 for r in rows if r.get("deadline_met") is False)
    run_warm = [r["solve_ns"] / 1e6 for r in rows if r.get("warm_started") and r.get("solve_ns") is not None]
    warm += run_warm
    cold += [r["solve_ns"] / 1e6 for r in rows if r.get("warm_started") is False and r.get("solve_ns") is not None]
    cycle_ms += [r["cycle_ns"] / 1e6 for r in rows if "cycle_ns" in r]
    exit_code = open(os.path.join(d, "sim-exit")).read().strip()
    verdict = "inside" if exit_code == "0" else f"NOT inside (exit {exit_code})"
    misses += run_misses
    inside += exit_code == "0"
    cycles += len(rows)
    print(f"run {run}: {len(rows)} cycles, {run_misses} deadline misses, {verdict}, "
          f"warm solve p99 {percentile(run_warm, 99):.2f} ms")
print(f"\n{runs} runs, {cycles} cycles: {misses} deadline misses, {inside}/{runs} inside")
print(f"cycle  p50 {percentile(cycle_ms, 50):.2f}  p99 {percentile(cycle_ms, 99):.2f}  max {max(cycle_ms):.2f} ms")
print(f"warm solve ({len(warm)})  p50 {percentile(warm, 50):.2f}  p99 {percentile(warm, 99):.2f}  max {max(warm):.2f} ms")
if cold:
    print(f"cold solve ({len(cold)})  p50 {percentile(cold, 50):.2f}  p99 {percentile(cold, 99):.2f}  max {max(cold):.2f} ms")
EOF
