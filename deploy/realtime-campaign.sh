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
#
# Environment:
#   CIS_LOAD=N   N busy loops at normal priority beside the stack (the load
#                of issue 13's measurement; default 0)
#   CIS_RT=1     the real-time mode: SCHED_FIFO, memory locked, the planner
#                alone on CPU 1, the sim and perception-stub on CPU 0
#   CIS_SUMMARY_ONLY=1  run nothing: judge and summarise OUT_DIR's runs again
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-30}
distribution=${2:-deploy/campaign/d1.toml}
out=${3:-out/realtime-d1}

cargo build --release --quiet -p perception-stub -p planner-node -p vehicle-sim -p cis-planner --bins
bin=target/release
mkdir -p "$out"

if [[ "${CIS_SUMMARY_ONLY:-0}" == 1 ]]; then
  for ((run = 0; run < runs; run++)); do
    dir="$out/run-$run"
    "$bin/cis" judge "$dir/trajectory.json" > "$dir/judge.json" 2> "$dir/judge.log" || true
  done
else
load=${CIS_LOAD:-0}
planner_rt=() sim_rt=() perception_rt=()
if [[ "${CIS_RT:-0}" == 1 ]]; then
  last_cpu=$(($(nproc) - 1))
  planner_rt=(--rt-priority 80 --lock-memory --cpus "$last_cpu")
  sim_rt=(--rt-priority 90 --lock-memory --cpus 0)
  perception_rt=(--rt-priority 70 --lock-memory --cpus 0)
fi
echo "realtime-campaign: $runs runs of $distribution, load $load busy loops, real-time mode ${CIS_RT:-0}"

loaders=()
stop_load() {
  for pid in "${loaders[@]}"; do kill "$pid" 2>/dev/null || true; done
  loaders=()
}
for ((i = 0; i < load; i++)); do
  bash -c 'while :; do :; done' &
  loaders+=($!)
done

pids=()
stop_all() {
  for pid in "${pids[@]}"; do kill -TERM "$pid" 2>/dev/null || true; done
  for pid in "${pids[@]}"; do wait "$pid" 2>/dev/null || true; done
  pids=()
}
trap 'echo "realtime-campaign: interrupted"; stop_all; stop_load; exit 130' INT TERM
trap 'stop_all; stop_load' EXIT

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
    "${perception_rt[@]}" 2> "$dir/perception.log" &
  pids+=($!)
  "$bin/planner" --audit "$dir/audit.jsonl" "${planner_rt[@]}" 2> "$dir/planner.log" &
  pids+=($!)
  set +e
  "$bin/vehicle-sim" --wait-for planner,perception-stub --run 3 --plant "$dir/plant.toml" \
    --noise-seed "$sensor_seed" --out "$dir/trajectory.json" "${sim_rt[@]}" 2> "$dir/vehicle-sim.log"
  echo "$?" > "$dir/sim-exit"
  # The campaign's criteria (the sim's own verdict also counts the 8 deg slip limit).
  "$bin/cis" judge "$dir/trajectory.json" > "$dir/judge.json" 2> "$dir/judge.log"
  set -e
  stop_all
done
stop_load

fi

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
misses = inside = cycles = all_limits = 0
for run in range(runs):
    d = os.path.join(out, f"run-{run}")
    rows = [json.loads(l) for l in open(os.path.join(d, "audit.jsonl")) if l.strip()]
    run_misses = sum(1 for r in rows if r.get("deadline_met") is False)
    run_warm = [r["solve_ns"] / 1e6 for r in rows if r.get("warm_started") and r.get("solve_ns") is not None]
    warm += run_warm
    cold += [r["solve_ns"] / 1e6 for r in rows if r.get("warm_started") is False and r.get("solve_ns") is not None]
    cycle_ms += [r["cycle_ns"] / 1e6 for r in rows if "cycle_ns" in r]
    exit_code = open(os.path.join(d, "sim-exit")).read().strip()
    try:
        judged = json.load(open(os.path.join(d, "judge.json")))
    except (OSError, ValueError):
        judged = {"passed": False, "metrics": {}}
    m = judged["metrics"]
    verdict = ("passed" if judged["passed"] else "FAILED") + (
        f" (CG outside {m.get('worst_cg_outside_m', float('nan')):+.3f} m, "
        f"peak {judged.get('peak_slip_deg', float('nan')):.2f} deg, "
        f"every path limit {'held' if exit_code == '0' else 'NOT held'})")
    misses += run_misses
    inside += judged["passed"]
    all_limits += exit_code == "0"
    cycles += len(rows)
    print(f"run {run}: {len(rows)} cycles, {run_misses} deadline misses, {verdict}, "
          f"warm solve p99 {percentile(run_warm, 99):.2f} ms")
print(f"\n{runs} runs, {cycles} cycles: {misses} deadline misses; {inside}/{runs} pass the campaign's criteria "
      f"(CG inside, body on the road and off the obstacle, no spin); {all_limits}/{runs} held every path limit (slip <= 8 deg too)")
print(f"cycle  p50 {percentile(cycle_ms, 50):.2f}  p99 {percentile(cycle_ms, 99):.2f}  max {max(cycle_ms):.2f} ms")
print(f"warm solve ({len(warm)})  p50 {percentile(warm, 50):.2f}  p99 {percentile(warm, 99):.2f}  max {max(warm):.2f} ms")
if cold:
    print(f"cold solve ({len(cold)})  p50 {percentile(cold, 50):.2f}  p99 {percentile(cold, 99):.2f}  max {max(cold):.2f} ms")
EOF
