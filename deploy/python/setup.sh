#!/usr/bin/env bash
# Idempotent: a virtual environment in target/python with the pinned
# packages of deploy/python/requirements.txt (eclipse-zenoh, jsonschema,
# websockets).
# Prints the environment's python.
set -euo pipefail
cd "$(dirname "$0")/../.."
venv="$PWD/target/python"
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv" >&2
fi
# Already satisfied pins cost pip about a second and no download.
"$venv/bin/pip" install --quiet --disable-pip-version-check -r deploy/python/requirements.txt >&2
echo "$venv/bin/python"
