#!/usr/bin/env bash
# The one command: train a policy and write models/<name>/ (relative to the repo root).
#   training/train.sh laei --seed 0      # LAEI model
#   training/train.sh ppo  --seed 0      # PPO baseline
# Extra flags go to train.py (e.g. --minutes 20). Creates training/.venv on first use.
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
VENV="$HERE/.venv"
STAMP="$VENV/.requirements.sha256"
WANT="$(sha256sum "$HERE/requirements.txt" | cut -d' ' -f1)"
if [ ! -x "$VENV/bin/python" ]; then
    python3 -m venv "$VENV"
fi
if [ "$(cat "$STAMP" 2>/dev/null || true)" != "$WANT" ]; then
    "$VENV/bin/pip" install --upgrade pip
    "$VENV/bin/pip" install -r "$HERE/requirements.txt"
    echo "$WANT" > "$STAMP"
fi
exec "$VENV/bin/python" "$HERE/train.py" "$@"
