#!/usr/bin/env bash
# The main job: plan the seed scenario (front-only, outside change, r = 500 m,
# obstacle 55 m), verify it, and write its plot and JSON under out/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash deploy/setup.sh
mkdir -p out
cargo build --release -p cis-planner --bin cis
./target/release/cis plan --scenario seed --plot out/seed.svg
./target/release/cis plan --scenario seed --json > out/seed.json
echo "wrote out/seed.svg and out/seed.json"
