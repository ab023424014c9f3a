#!/usr/bin/env bash
# GPU checks of the paper path, under 8 minutes in all, on one NVIDIA GPU (results: $OUT or ./gpu_check/):
#   1. ManiSkill GPU backend, ObjectNav, num_envs 64 and 256, each env its own house: env steps/s, GPU named
#   2. the DD-PPO process group (cpu:gloo,cuda:nccl) all-reduces CPU and CUDA tensors
#   3. a 2-minute burst of `pbrl train experiment=paper_procthor_objectnav` (random CLIP, said explicitly):
#      frames/s from its metrics.jsonl
#   bash benchmarks/gpu_check.sh            (CPU-only: bash benchmarks/gpu_check.sh --cpu checks the script)
set -u
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
[ -x "$PY" ] || PY=python3
OUT=${OUT:-gpu_check}
mkdir -p "$OUT"
CPU=""
[ "${1:-}" = "--cpu" ] && CPU="--cpu"
log() { echo "[$(date +%T)] $*"; }
log "GPU: $(nvidia-smi -L 2>/dev/null || echo 'none (nvidia-smi not found)')" | tee "$OUT/summary.txt"
export MS_RENDERER_LOG_LEVEL=error

log "1. env throughput (ManiSkill GPU backend)" | tee -a "$OUT/summary.txt"
for n in 64 256; do
  timeout -k 10 $([ "$n" = 64 ] && echo 110 || echo 170) "$PY" benchmarks/gpu_check.py envs --num-envs "$n" $CPU \
    2>"$OUT/envs_$n.err" | tee -a "$OUT/summary.txt" || log "   num_envs=$n failed or timed out (rc $?): tail of $OUT/envs_$n.err:" | tee -a "$OUT/summary.txt"
  tail -n 5 "$OUT/envs_$n.err" >>"$OUT/summary.txt"
  [ -n "$CPU" ] && break
done

log "2. DD-PPO collectives" | tee -a "$OUT/summary.txt"
timeout -k 5 40 "$PY" benchmarks/gpu_check.py collectives $CPU 2>"$OUT/collectives.err" | tee -a "$OUT/summary.txt" \
  || { log "   failed (rc $?)"; tail -n 5 "$OUT/collectives.err"; } | tee -a "$OUT/summary.txt"

log "3. 2-minute paper-preset burst" | tee -a "$OUT/summary.txt"
RUN="$OUT/burst"
rm -rf "$RUN"
EXTRA=()
[ -n "$CPU" ] && EXTRA=(device=cpu env.sim_backend=cpu env.num_envs=1 env.resolution=64)
# SIGTERM after 120 s: the trainer checkpoints and stops (pbrl/training/ppo.py)
timeout -s TERM -k 30 120 "$PY" -m pbrl.cli train experiment=paper_procthor_objectnav \
  model.visual_encoder.weights=random "hydra.run.dir=$RUN" logging.progress=false logging.wandb=false \
  checkpoint.every_frames=100000000 "${EXTRA[@]}" >"$OUT/burst.out" 2>"$OUT/burst.err"
log "   trainer exit code $? (124/130/143 = stopped by the 2-minute limit)" | tee -a "$OUT/summary.txt"
"$PY" - "$RUN/metrics.jsonl" <<'PY' | tee -a "$OUT/summary.txt"
import json, sys
try:
    rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
except OSError:
    rows = []
if not rows:
    print("   no update finished in the burst (see burst.err)")
else:
    fps = [r["perf/fps"] for r in rows]
    tail = fps[len(fps) // 2:]
    print(f"   {len(rows)} updates, {rows[-1]['frames']} frames in {rows[-1]['time']:.0f} s of training: "
          f"{rows[-1]['frames'] / max(rows[-1]['time'], 1e-9):.0f} frames/s overall, "
          f"{sum(tail) / len(tail):.0f} frames/s over the last {len(tail)} updates")
PY
tail -n 5 "$OUT/burst.err" >>"$OUT/summary.txt"
log "done; everything in $OUT/summary.txt"
