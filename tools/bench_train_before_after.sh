#!/usr/bin/env bash
# Training SPS of the `train` command at 1,024 hoverfly `goal` envs (64 steps x 3 iterations, the
# last iteration's running SPS) for a BEFORE commit and the working tree, one after the other in
# the same run (these 2-core machines are noisy: compare only figures from one run).
#   tools/bench_train_before_after.sh [BEFORE_COMMIT] [ENVS] [TASK] [SPECIES]
# e.g. tools/bench_train_before_after.sh 6f1562d 64 avoid hoverfly
set -eu
cd "$(dirname "$0")/.."
BEFORE=${1:-3ae4334}
ENVS=${2:-1024}
TASK=${3:-goal}
SPECIES=${4:-hoverfly}
PY=$PWD/.venv/bin/python
export TI_SKIP_VERSION_CHECK=ON TI_OFFLINE_CACHE_FILE_PATH=$PWD/.cache/taichi OMP_NUM_THREADS=1
TMP=$(mktemp -d)
trap 'git worktree remove --force "$TMP/before" >/dev/null 2>&1 || true; rm -rf "$TMP"' EXIT
git worktree add -f "$TMP/before" "$BEFORE" -q
STEPS=$((ENVS * 64 * 3))
run() {  # $1 = source tree, $2 = label
  (cd "$1" && "$PY" -m taichi_insect train --task "$TASK" --species "$SPECIES" --num-envs "$ENVS" \
     --total-timesteps "$STEPS" --run-dir "$TMP/$2" --no-progress --json > "$TMP/$2.json" 2> "$TMP/$2.err")
  "$PY" - "$TMP/$2" "$2" "$TASK" <<'PY'
import csv, json, sys
rows = list(csv.DictReader(open(sys.argv[1] + "/scalars.csv")))
print(json.dumps({"tree": sys.argv[2], "task": sys.argv[3], "iterations": len(rows), "training_sps": float(rows[-1]["charts/SPS"])}))
PY
}
run "$TMP/before" "before_$BEFORE"
run "$PWD" "after"
