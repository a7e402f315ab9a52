#!/usr/bin/env bash
# SIGKILL of the primary mothership at random instants, N times (issue #6): each run is a whole
# `laei demo` in which UAV 3 is killed at 10 s (so the kill can land before, during and after the
# failure detection and its recovery) and the primary is SIGKILLed at a random instant in
# 2..16 s. Each demo audits, from a tap on the swarm relay, that the journal the kill left and the
# backup's takeover hold every assignment the UAVs acknowledged, every failed mark and the epoch
# (`journal_audit` in its summary.json). Prints one line per run and a total; fails on any loss.
#
#   scripts/chaos-kill-primary.sh [RUNS (20)] [LAEI (target/debug/laei)] [OUT (out/chaos-kill)] [SEED (1)]
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-20}
laei=${2:-target/debug/laei}
out=${3:-out/chaos-kill}
seed=${4:-1}
[ -x "$laei" ] || { echo "missing $laei (cargo build)"; exit 1; }
mkdir -p "$out"
# Kill instants: uniform in [2, 16) s from the seed, reproducible.
mapfile -t instants < <(python3 -c "
import random; r = random.Random($seed)
for _ in range($runs): print(f'{r.uniform(2, 16):.2f}')")
fail=0
printf '%-4s %-8s %-8s %-10s %-10s %-8s %-7s %s\n' run kill_s acked_ep journal_ep backup_ep failed mission verdict
for i in $(seq 1 "$runs"); do
  t=${instants[$((i - 1))]}
  dir="$out/run-$i"
  rc=0
  "$laei" --log warn demo --kill-uav 3 --at 10 --kill-mothership --kill-mothership-at "$t" \
    --out "$dir" > "$dir.txt" 2>&1 || rc=$?
  line=$(python3 - "$dir/summary.json" "$rc" "$t" "$i" <<'PY'
import json, sys
path, rc, t, i = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
try:
    s = json.load(open(path))
except Exception as e:
    print(f"{i:<4} {t:<8} no summary.json ({e})"); sys.exit(1)
a = s.get("journal_audit") or {}
ok = a.get("ok") is True
failed = ",".join(map(str, a.get("backup_failed", []))) or "-"
verdict = "nothing lost" if ok else "LOST: " + "; ".join(a.get("losses", ["no audit"]))
mission = "ok" if s.get("ok") else "FAILED"
print(f"{i:<4} {t:<8} {a.get('acked_epoch','-'):<8} {str(a.get('journal_epoch','-')):<10} "
      f"{str(a.get('backup_epoch','-')):<10} {failed:<8} {mission:<7} {verdict}")
sys.exit(0 if ok else 1)
PY
) || fail=$((fail + 1))
  echo "$line"
done
echo "$((runs - fail))/$runs runs lost nothing acknowledged (logs and summaries in $out)"
[ "$fail" -eq 0 ]
