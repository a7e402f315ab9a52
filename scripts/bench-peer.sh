#!/usr/bin/env bash
# laei bridge side by side with its peer, MAVSDK-Python (issue #6): one mock PX4 with three
# vehicles (config/bench-peer.toml). UAV 1 is flown by `laei bridge` (learned policy + safety
# filter), UAV 2 by scripts/mavsdk_offboard.py on MAVSDK-Python 3.x (a gRPC client of the
# mavsdk_server its wheel ships), UAV 3 by the same script on MAVSDK-Python 4.x (the native
# library in-process), all streaming velocity setpoints at the fleet's setpoint rate, for one
# window of SECONDS (default 60). Prints the table and writes out/bench-peer/summary.json and
# summary.md.
#
#   scripts/bench-peer.sh [SECONDS]
#
# The venvs live outside the repository and are made on the first run with the pinned versions:
# $LAEI_VENV_MAVSDK (default ~/.cache/laei/venv-mavsdk) and $LAEI_VENV_MAVSDK4 (default
# ~/.cache/laei/venv-mavsdk4). LAEI_BIN picks the laei binary (default $CARGO_TARGET_DIR/release/laei, or
# target/release/laei; built if missing).
set -euo pipefail
cd "$(dirname "$0")/.."

seconds="${1:-60}"
bin="${LAEI_BIN:-${CARGO_TARGET_DIR:-target}/release/laei}"

# venv DIR PIN [MORE PINS]: DIR has PIN's mavsdk, or is made anew with it.
venv() {
  local dir="$1" pin="$2"
  shift
  if ! "$dir/bin/python" -c "import importlib.metadata as m, sys; sys.exit(m.version('mavsdk') != '${pin#mavsdk==}')" 2>/dev/null; then
    echo "== making $dir ($*) ==" >&2
    rm -rf "$dir"
    python3 -m venv "$dir"
    "$dir/bin/pip" install --quiet --disable-pip-version-check "$@"
  fi
}
grpc="${LAEI_VENV_MAVSDK:-$HOME/.cache/laei/venv-mavsdk}"
native="${LAEI_VENV_MAVSDK4:-$HOME/.cache/laei/venv-mavsdk4}"
# 3.17.4 is the last gRPC release under the name `mavsdk` (it continues as `mavsdk-grpc`); grpcio
# and protobuf are pinned at what it resolved to when these numbers were first taken.
venv "$grpc" mavsdk==3.17.4 grpcio==1.86.0 protobuf==7.37.0
venv "$native" mavsdk==4.1.0

if [ ! -x "$bin" ]; then
  echo "== building $bin ==" >&2
  cargo build --release
fi

# No trap needed here: exec hands this process to laei, which ends the mock, the bridge and each
# MAVSDK script's whole process group (mavsdk_server too) on exit, on Ctrl-C and on SIGTERM.
exec "$bin" bench peer --seconds "$seconds" \
  --python "$grpc/bin/python" --python "$native/bin/python"
