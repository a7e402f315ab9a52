#!/usr/bin/env bash
# The edge device in the loop, as the paper ran it with a Jetson Nano: `laei policy-serve` runs
# the aarch64 build under qemu-aarch64 (the stand-in for the board), and the host's `laei eval
# --remote-policy` flies the canonical scenario with it, timing every round trip and checking each
# action against local inference. Prints the latency table; fails on a mismatch.
#
#   scripts/edge-in-the-loop.sh [AARCH64_LAEI] [HOST_LAEI] [OUT_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
tgt=${CARGO_TARGET_DIR:-target}
board=${1:-$tgt/aarch64-unknown-linux-gnu/cross/laei}
host=${2:-$tgt/debug/laei}
out=${3:-out/edge}
# Built when missing (the aarch64 one with the `cross` profile: needs gcc-aarch64-linux-gnu, the
# linker .cargo/config.toml names, and `rustup target add aarch64-unknown-linux-gnu`, as
# scripts/test.sh sets up).
if [ ! -x "$board" ] && [ -z "${1:-}" ]; then
  echo "== building $board ==" >&2
  cargo build --profile cross --target aarch64-unknown-linux-gnu --no-default-features --bin laei
fi
if [ ! -x "$host" ] && [ -z "${2:-}" ]; then
  echo "== building $host ==" >&2
  cargo build --bin laei
fi
for f in "$board" "$host"; do
  [ -x "$f" ] || { echo "missing $f"; exit 1; }
done
mkdir -p "$out"
ready="$out/server.out"
qemu-aarch64 -L /usr/aarch64-linux-gnu "$board" policy-serve --bind 127.0.0.1:0 > "$ready" 2> "$out/server.log" &
pid=$!
trap 'kill $pid 2>/dev/null || true' EXIT
for _ in $(seq 1 120); do
  grep -q '^READY' "$ready" && break
  kill -0 $pid 2>/dev/null || { cat "$out/server.log"; echo "policy-serve under qemu exited"; exit 1; }
  sleep 0.5
done
addr=$(sed -n 's/^READY .*"addr":"\([^"]*\)".*/\1/p' "$ready")
arch=$(sed -n 's/^READY .*"arch":"\([^"]*\)".*/\1/p' "$ready")
[ -n "$addr" ] || { echo "no READY line from policy-serve"; exit 1; }
echo "policy-serve ($arch under qemu) at $addr"
"$host" eval --seeds 0 --methods LAEI --remote-policy "$addr" --out "$out" | sed -n '/^## Edge device/,$p'
python3 - "$out/summary.json" <<'PY'
import json, sys
e = json.load(open(sys.argv[1]))["edge"]
print(f"edge: {e['round_trips']} round trips, median {e['rtt_median_us']/1e3:.2f} ms, p99 {e['rtt_p99_us']/1e3:.2f} ms, max |diff| {e['max_abs_diff']:.2e}, mismatches {e['mismatches']}")
sys.exit(1 if e["mismatches"] or not e["round_trips"] else 0)
PY
