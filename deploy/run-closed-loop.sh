#!/usr/bin/env bash
# The main job: the seed scenario in closed loop. Starts perception-stub,
# planner and vehicle-sim as separate processes talking over iceoryx2 shared
# memory, waits for the manoeuvre to finish, stops them cleanly and prints
# the outcome, the audit summary and the plot.
#
#   bash deploy/run-closed-loop.sh [--realtime] [extra vehicle-sim flags...]
#
# Lockstep by default (deterministic: the sim waits for each cycle's
# command); --realtime paces the sim by the wall clock with the planner's
# 80 ms deadline. Output goes to out/.
set -euo pipefail
cd "$(dirname "$0")/.."

mode=(--lockstep)
if [ "${1:-}" = "--realtime" ]; then
  mode=()
  shift
fi

bash deploy/setup.sh
cargo build --release --quiet -p perception-stub -p planner-node -p vehicle-sim -p cis-planner --bins
bin=target/release
mkdir -p out
rm -f out/audit.jsonl out/trajectory.json out/trajectory.csv

# A namespace of our own, so that other runs on this host do not interfere.
export CIS_IPC_NAMESPACE="cis-run-$$"
pids=()
stop_all() {
  for pid in "${pids[@]}"; do kill -TERM "$pid" 2>/dev/null || true; done
  for pid in "${pids[@]}"; do wait "$pid" 2>/dev/null || true; done
  pids=()
}
trap 'echo "run-closed-loop: interrupted, stopping the processes"; stop_all; exit 130' INT TERM
trap 'stop_all' EXIT

"$bin/perception-stub" 2> out/perception.log &
pids+=($!)
"$bin/planner" "${mode[@]}" --audit out/audit.jsonl 2> out/planner.log &
pids+=($!)

set +e
"$bin/vehicle-sim" "${mode[@]}" --wait-for planner,perception-stub --run 3 --out out/trajectory.json "$@" 2> out/vehicle-sim.log
sim_status=$?
set -e
stop_all

echo
"$bin/cis" audit out/audit.jsonl
"$bin/cis" plan --scenario seed --plot out/closed-loop.svg --actual out/trajectory.json > out/open-loop-plan.txt
echo "run-closed-loop: wrote out/closed-loop.svg (plan and actual), out/trajectory.{json,csv}, out/audit.jsonl, out/*.log"
if [ "$sim_status" -eq 0 ]; then
  echo "run-closed-loop: the car stayed inside the tube"
else
  echo "run-closed-loop: the car did NOT stay inside the tube (vehicle-sim exit $sim_status)"
fi
exit "$sim_status"
