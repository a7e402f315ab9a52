#!/usr/bin/env bash
# Runs every test of laei on a fresh machine: installs what the tests need (a Python venv with
# pymavlink for the independent PX4 stand-in), then rustfmt, clippy -D warnings, and the whole
# cargo test suite (unit, property, golden-byte, and end-to-end missions over UDP).
set -euo pipefail
cd "$(dirname "$0")/.."

# socat makes the pseudo-terminal pair the serial-link test flies over.
if ! command -v socat >/dev/null 2>&1; then
  echo "== installing socat =="
  if [ "$(id -u)" = 0 ]; then apt-get update -qq && apt-get install -y -qq socat; else sudo apt-get update -qq && sudo apt-get install -y -qq socat; fi
fi

venv=.venv
if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c 'import pymavlink' 2>/dev/null; then
  echo "== setting up $venv (pymavlink) =="
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet --disable-pip-version-check -r tests/requirements.txt
fi
export LAEI_PYTHON="$PWD/$venv/bin/python"

echo "== cargo fmt --check =="
cargo fmt --all -- --check
echo "== cargo clippy --all-targets -- -D warnings =="
cargo clippy --workspace --all-targets --quiet -- -D warnings
echo "== cargo test =="
mkdir -p target
cargo test --workspace --no-fail-fast 2>&1 | tee target/test-output.txt
