#!/usr/bin/env bash
# The LAEI model as shipped in models/laei (recipe v2, two stages; issue 22), in one command:
#   training/train-laei.sh [OUT]          # OUT (relative to the repo root) defaults to models/laei
# Stage 1: 28 min from scratch (seed 0); stage 2: 38 more min from stage 1's weights (seed 1).
# These are the commands models/laei/metadata.json records (its stage 2 wrote to
# models/candidates/laei-v2b, copied to models/laei when it shipped). The budget is wall time, so
# the iteration count (and the exact weights) depends on the machine's load.
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
cd "$HERE/.."
OUT="${1:-models/laei}"
STAGE1="$(mktemp -d)"
trap 'rm -rf "$STAGE1"' EXIT
"$HERE/train.sh" laei --seed 0 --recipe v2 --ckpt training/checkpoints/laei-v2-stage1.pt --out "$STAGE1"
"$HERE/train.sh" laei --seed 1 --recipe v2 --init training/checkpoints/laei-v2-stage1.pt --minutes 38 --out "$OUT"
