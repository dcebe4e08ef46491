#!/usr/bin/env bash
# Installs the system packages the build, the tests and the main job need.
# Idempotent: packages already present are left alone.
set -euo pipefail

packages=(
  coinor-libipopt-dev # IPOPT 3.11.9 with MUMPS, linked by ipopt-sys
  libclang-dev        # bindgen in ipopt-sys's build script
  pkg-config
  cmake               # builds ipopt-sys's C shim
  g++
  libopenblas0-serial # optimised BLAS for MUMPS (replaces the reference libblas.so.3); serial: one core per solve
  iproute2            # network namespaces for the multi-host tests
)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

if [ "${#missing[@]}" -eq 0 ]; then
  echo "setup: all system packages present"
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
echo "setup: installing ${missing[*]}"
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
