#!/usr/bin/env bash
# ObjectNav on cpu_quick with per-prompt distillation (docs/training.md, "Per-prompt distillation
# from specialists"): three 1.2M-frame training runs, about 30 min on 2 CPU cores, then the
# 500-episode K+1 table and the weight sweep of the student, as the demo's stage 2 runs them.
#
#   bash scripts/distill_objectnav.sh [OUT_DIR [SEED]]      (default outputs/distill, seed 0)
#
#   1. specialist  the object-exploration specialist (Prioritized EmbCLIP, object scale 23.4)
#   2. promptable  cpu_quick as the demo trains it: the house prompts' teacher
#   3. student     cpu_quick at object scale 17.55, taught by 1 on object prompts and 2 on house prompts
#
# Each stage resumes its run dir when interrupted and returns at once when its run is complete, so
# rerunning the script after a stop goes on where it was. Extra stage overrides: STUDENT_OVERRIDES.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
OUT="${1:-outputs/distill}"
SEED="${2:-0}"
PBRL="${PBRL:-$ROOT/.venv/bin/pbrl}"
[ -x "$PBRL" ] || { echo "distill_objectnav.sh: no pbrl at $PBRL (run bash scripts/setup.sh first)" >&2; exit 2; }
[[ "$SEED" =~ ^[0-9]+$ ]] || { echo "distill_objectnav.sh: SEED must be a non-negative integer, not '$SEED'" >&2; exit 2; }

train() {  # name, overrides...: one pbrl train run in $OUT/<name>, resumed when it holds a checkpoint
  local name="$1"; shift
  local resume=()
  [ -f "$OUT/$name/checkpoints/last.pt" ] && resume=(resume=true)
  echo "== $name → $OUT/$name"
  "$PBRL" train experiment=cpu_quick "seed=$SEED" "name=$name" "run_dir=$OUT/$name" "${resume[@]}" "$@"
}

train specialist baseline=prioritized baseline.objective=3 algo.objective_scales.object_exploration=23.4
train promptable
# shellcheck disable=SC2086  # STUDENT_OVERRIDES: space-separated Hydra overrides
train student algo.objective_scales.object_exploration=17.55 \
  "+algo.teachers.object_exploration=$OUT/specialist/checkpoints/last.pt" \
  "+algo.teachers.house_exploration=$OUT/promptable/checkpoints/last.pt" ${STUDENT_OVERRIDES:-}

echo "== eval → $OUT/eval"
"$PBRL" eval "checkpoint=$OUT/student/checkpoints/last.pt" episodes=500 env.max_steps=150 \
  env.house.preset=small "seed=$SEED" processes=auto "plots=[sweep]" sweep.points=6 sweep.episodes=256 \
  "out_dir=$OUT/eval"
