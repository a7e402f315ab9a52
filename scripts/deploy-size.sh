#!/usr/bin/env bash
# The companion computer's build: the `laei` binary without the lab (`--no-default-features`),
# `--profile deploy` (stripped, LTO), for aarch64 (Jetson-class boards). Prints its size and the
# crates it links beside the full lab build's, checks that no lab crate (mock PX4, simulator,
# plotting, font, fault injection) is in its tree, and fails if the stripped binary is 15 MB or
# more.
#
#   scripts/deploy-size.sh [TARGET]          # default aarch64-unknown-linux-gnu; `host` for this machine
#   scripts/deploy-size.sh --tree [TARGET]   # the crate check only, no build (scripts/test.sh runs it)
#
# Needs what scripts/test.sh installs for aarch64 (gcc-aarch64-linux-gnu, the rustup target).
# The first build of tract with LTO takes ~20 minutes of CPU here.
set -euo pipefail
cd "$(dirname "$0")/.."
tree_only=0
if [ "${1:-}" = --tree ]; then tree_only=1; shift; fi
target=${1:-aarch64-unknown-linux-gnu}
tgt=${CARGO_TARGET_DIR:-target}
limit_mb=15
if [ "$target" = host ]; then
  target=$(rustc -vV | sed -n 's/^host: //p')
fi

crates() { # the crates a build links (normal edges, no proc-macros), one per line
  cargo tree --target "$target" -e normal,no-proc-macro --prefix none "$@" 2>/dev/null \
    | sed 's/ (\*)$//' | awk 'NF {print $1}' | sort -u
}
product=$(crates -p laei --no-default-features)
lab=$(crates -p laei)
bridge=$(crates -p laei-bridge)

forbidden='^(laei-lab|laei-mock-px4|laei-sim|plotters|plotters-svg|resvg|usvg|tiny-skia|dejavu|indicatif)$'
leaked=$(echo "$product" | grep -E "$forbidden" || true)
if [ -n "$leaked" ]; then
  echo "FAIL: the vehicle build links lab crates: $leaked" >&2
  exit 1
fi
if [ "$tree_only" = 1 ]; then
  echo "vehicle build ($target): $(echo "$product" | wc -l) crates, no lab crate (mock PX4, simulator, plotting, font, fault injection); with the lab: $(echo "$lab" | wc -l)"
  exit 0
fi

echo "== the vehicle build: cargo build --profile deploy --target $target --no-default-features --bin laei =="
cargo build --profile deploy --target "$target" --no-default-features --bin laei
bin="$tgt/$target/deploy/laei"
bytes=$(stat -c %s "$bin")

printf '\n%-44s %10s %8s\n' "build ($target)" "size" "crates"
printf '%-44s %10s %8s\n' "laei (deploy, no lab): what a vehicle runs" "$(awk -v b="$bytes" 'BEGIN {printf "%.1f MB", b/1e6}')" "$(echo "$product" | wc -l)"
printf '%-44s %10s %8s\n' "laei with the lab (cargo build, default)" "-" "$(echo "$lab" | wc -l)"
printf '%-44s %10s %8s\n' "laei-bridge (the flight library alone)" "-" "$(echo "$bridge" | wc -l)"
echo
if grep -qa LAEI_EXIT_WITH_PARENT "$bin"; then
  echo "FAIL: $bin carries the harness's exit path (LAEI_EXIT_WITH_PARENT)" >&2
  exit 1
fi
echo "no lab crate in the vehicle build's tree (mock PX4, simulator, plotting, font, fault injection)"
if [ "$bytes" -ge $((limit_mb * 1000000)) ]; then
  echo "FAIL: $bin is $bytes bytes, over $limit_mb MB" >&2
  exit 1
fi
echo "$bin: $bytes bytes, under $limit_mb MB"
