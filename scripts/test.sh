#!/usr/bin/env bash
# Runs every test of laei on a fresh machine: installs what the tests need (a Python venv with
# pymavlink for the independent PX4 stand-in, MAVSDK-Python for the MAVSDK offboard flight), then
# rustfmt, clippy -D warnings, and the whole cargo test suite (unit, property, golden-byte, and
# end-to-end missions over UDP).
set -euo pipefail
cd "$(dirname "$0")/.."

# socat makes the pseudo-terminal pair the serial-link test flies over.
if ! command -v socat >/dev/null 2>&1; then
  echo "== installing socat =="
  if [ "$(id -u)" = 0 ]; then apt-get update -qq && apt-get install -y -qq socat; else sudo apt-get update -qq && sudo apt-get install -y -qq socat; fi
fi

# The fleet map's browser test drives Debian's headless Chromium through its chromedriver.
if ! command -v chromium >/dev/null 2>&1 || ! command -v chromedriver >/dev/null 2>&1; then
  echo "== installing chromium and chromium-driver =="
  sudo=""; [ "$(id -u)" = 0 ] || sudo=sudo
  $sudo apt-get update -qq && DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq chromium chromium-driver
fi

# The aarch64 part: a cross linker, qemu-user to run the tests, the rustup target.
aarch64=aarch64-unknown-linux-gnu
if ! command -v aarch64-linux-gnu-gcc >/dev/null 2>&1 || ! command -v qemu-aarch64 >/dev/null 2>&1; then
  echo "== installing gcc-aarch64-linux-gnu and qemu-user =="
  sudo=""; [ "$(id -u)" = 0 ] || sudo=sudo
  $sudo apt-get update -qq && $sudo apt-get install -y -qq gcc-aarch64-linux-gnu libc6-dev-arm64-cross qemu-user
fi
if ! rustup target list --installed | grep -qx "$aarch64"; then
  echo "== rustup target add $aarch64 =="
  rustup target add "$aarch64"
fi

venv=.venv
# Every module tests/requirements.txt brings, so a venv made before one was added is upgraded;
# mavsdk.offboard is the gRPC MAVSDK-Python (mavsdk<4) that tests/mavsdk_offboard.py is written
# for, selenium drives the browser test.
if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -W ignore -c 'import pymavlink, onnxruntime, mavsdk.offboard, selenium' 2>/dev/null; then
  echo "== setting up $venv (pymavlink, onnxruntime, mavsdk, selenium) =="
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet --disable-pip-version-check -r tests/requirements.txt
fi
export LAEI_PYTHON="$PWD/$venv/bin/python"
# A clean clone gains nothing from incremental compilation, and its caches were a third of the
# test build's disk (CI ran out of space once).
export CARGO_INCREMENTAL="${CARGO_INCREMENTAL:-0}"

echo "== cargo fmt --check =="
cargo fmt --all -- --check
echo "== cargo clippy --all-targets -- -D warnings =="
cargo clippy --workspace --all-targets --quiet -- -D warnings
echo "== cargo test =="
mkdir -p target
cargo test --workspace --no-fail-fast 2>&1 | tee target/test-output.txt
echo "== the offboard state machine's model check: states explored =="
cargo test -p laei-bridge --lib model_check::every_interleaving -- --nocapture 2>&1 | grep -E '^(depth|model check)'
echo "== the vehicle build's crate tree holds no lab crate =="
./scripts/deploy-size.sh --tree
echo "== aarch64: the vehicle binary (no lab) cross-builds; the policy tests run under qemu-aarch64 =="
cargo build --profile cross --target "$aarch64" -p laei --no-default-features --bin laei --quiet
cargo test --profile cross --target "$aarch64" -p laei-policy --no-fail-fast 2>&1 | tee target/test-output-aarch64.txt
echo "== aarch64: the edge device in the loop (policy-serve under qemu-aarch64, laei eval --remote-policy) =="
# target/debug/laei is the binary cargo test built (building `-p laei` alone would unify other
# features and rebuild tract).
./scripts/edge-in-the-loop.sh target/aarch64-unknown-linux-gnu/cross/laei target/debug/laei target/edge
