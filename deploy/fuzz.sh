#!/usr/bin/env bash
# Runs every libFuzzer target (core/fuzz: the wire decoders and tube
# validation) for a bounded time each and fails on the first crash.
#
#   bash deploy/fuzz.sh [SECONDS_PER_TARGET]   (default 60)
#
# cargo-fuzz needs a nightly compiler's -Z flags; RUSTC_BOOTSTRAP=1 lets the
# stable toolchain accept them (the only toolchain these machines have).
# No sanitizer (-s none): the code is safe Rust, and what we look for is a
# panic, which libFuzzer reports as a crash either way.
set -euo pipefail
cd "$(dirname "$0")/../core"
seconds="${1:-60}"
if ! [[ "$seconds" =~ ^[0-9]+$ ]] || [ "$seconds" -eq 0 ]; then
  echo "fuzz: seconds per target must be a positive integer, got '$seconds'" >&2
  exit 2
fi
if ! cargo fuzz --version >/dev/null 2>&1; then
  echo "fuzz: installing cargo-fuzz"
  cargo install cargo-fuzz --version 0.13.2 --locked --quiet
fi
export RUSTC_BOOTSTRAP=1
targets=$(cargo fuzz list)
cargo fuzz build -s none -O >/dev/null
for target in $targets; do
  mkdir -p "fuzz/corpus/$target"
  line=$(cargo fuzz run -s none -O "$target" "fuzz/corpus/$target" -- \
      -max_total_time="$seconds" -print_final_stats=1 2>&1 | tee "fuzz/last-$target.log" \
      | grep -E '^Done [0-9]+ runs' || true)
  if [ -z "$line" ]; then
    echo "fuzz: $target FAILED (see core/fuzz/last-$target.log and core/fuzz/artifacts/$target)" >&2
    tail -30 "fuzz/last-$target.log" >&2
    exit 1
  fi
  echo "fuzz: $target: $line, no crash"
done
