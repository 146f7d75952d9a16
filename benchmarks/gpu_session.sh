#!/usr/bin/env bash
# The prepared run for a machine with a CUDA GPU (issue #17, item 7), one script, results under $OUT:
#   1. install the carried wheels (no registry there): $WHEELS/*.whl, --no-deps; a wheel split to fit a
#      64 MiB carry (`split -b 60M x.whl x.whl.part-`) is joined first; the project itself runs from the
#      checkout (PYTHONPATH), against the machine's own CUDA torch;
#   2. check that everything the env and the trainer import is there (else: $OUT/missing.txt, exit 3);
#   3. the backend parity test on the GPU (WARP_TEST_DEVICE=cuda: the CUDA-graph step vs the CPU backend),
#      then the upstream artifacts train needs, if absent (terrain: paper profile; motions: smoke profile,
#      enough for a throughput run);
#   4. benchmarks/env_step.py --backend warp --device cuda: 1024 and 4096 envs, proprio and depth, vs raw
#      mujoco_warp.step  ->  $OUT/env_step_warp.json;
#   5. a short paper-profile training run (TRAIN_ITERS iterations, 4096 envs, warp, CUDA)  ->  $OUT/train/;
#   6. $OUT/summary.json: GPU, steps/s at 4096 with and without depth, ratios to raw physics, s per PPO
#      iteration and the projected wall time of the 30k-iteration paper run (copy these into the README).
# Usage (repo root): OUT=/tmp/gpu WHEELS=wheels TRAIN_ITERS=200 bash benchmarks/gpu_session.sh
set -euo pipefail
OUT=${OUT:-artifacts/gpu_session}
WHEELS=${WHEELS:-wheels}
TRAIN_ITERS=${TRAIN_ITERS:-200}
PY=${PY:-python}
mkdir -p "$OUT"
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
export WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/parkourformer-warp-cache}  # not under $OUT: it would travel back
exec > >(tee -a "$OUT/session.log") 2>&1
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv || true

# 1. carried wheels
if [ -d "$WHEELS" ]; then
  for first in "$WHEELS"/*.part-aa; do
    [ -e "$first" ] || continue
    cat "${first%.part-aa}".part-* > "${first%.part-aa}"
  done
  ls "$WHEELS"/*.whl >/dev/null 2>&1 && $PY -m pip install --no-index --no-deps "$WHEELS"/*.whl
fi

# 2. imports
$PY - "$OUT" <<'EOF'
import importlib, sys
mods = ["torch", "mujoco", "mujoco_warp", "warp", "rsl_rl", "tensordict", "numba", "pyarrow", "yaml", "click",
        "blake3", "rich", "scipy", "pinocchio", "onnx", "matplotlib", "tensorboard", "trimesh", "mcap", "cv2",
        "pytest"]
missing = []
for m in mods:
    try:
        importlib.import_module(m)
    except Exception as exc:  # noqa: BLE001
        missing.append(f"{m}: {exc}")
import torch
if not torch.cuda.is_available():
    missing.append("torch: no CUDA device")
if missing:
    open(f"{sys.argv[1]}/missing.txt", "w").write("\n".join(missing) + "\n")
    print("missing:\n  " + "\n  ".join(missing))
    sys.exit(3)
print("imports ok; torch", torch.__version__, torch.cuda.get_device_name(0))
EOF

# 3. the CUDA-graph step against the CPU backend, then upstream artifacts
WARP_TEST_DEVICE=cuda $PY -m pytest -q -p no:cacheprovider tests/test_sim_warp.py -k "backend_step or rank" \
  | tee "$OUT/cuda_parity.txt" || echo "cuda parity FAILED (see cuda_parity.txt); continuing to the figures"
[ -f artifacts/terrain_gen/terrain.npz ] || $PY -m shared.pipeline.cli run --to terrain_gen --profile paper
[ -f artifacts/motion_retarget/motions.parquet ] || $PY -m shared.pipeline.cli run --to motion_retarget --profile smoke

# 4. env step benchmark
$PY benchmarks/env_step.py --backend warp --device cuda --envs 1024 4096 --out "$OUT/env_step_warp.json"

# 5. short paper-profile training
start=$(date +%s)
$PY -m stages.train --profile paper --out "$OUT/train" -s iterations="$TRAIN_ITERS" -s save_interval=100000
echo "$(( $(date +%s) - start ))" > "$OUT/train_wall_s.txt"

# 6. summary
$PY - "$OUT" "$TRAIN_ITERS" <<'EOF'
import json, statistics, sys
import pyarrow.parquet as pq
import torch
out, iters = sys.argv[1], int(sys.argv[2])
bench = json.load(open(f"{out}/env_step_warp.json"))
table = pq.read_table(f"{out}/train/metrics.parquet").to_pydict()
per_it = None
cols = [c for c in table if c.lower().replace(" ", "_") in ("perf/collection_time", "perf/learning_time")]
if len(cols) == 2:
    rows = [a + b for a, b in zip(table[cols[0]], table[cols[1]]) if a is not None and b is not None]
    per_it = statistics.median(rows[len(rows) // 5:])  # past the first fifth (graph capture, warm-up)
wall = float(open(f"{out}/train_wall_s.txt").read())
s = {"gpu": torch.cuda.get_device_name(0), "env_steps_per_s_proprio_4096": bench.get("steps_per_s_proprio_4096"),
     "env_steps_per_s_depth_4096": bench.get("steps_per_s_depth_4096"),
     "ratio_proprio_vs_raw_4096": bench.get("ratio_proprio_vs_raw_4096"),
     "ratio_depth_vs_raw_4096": bench.get("ratio_depth_vs_raw_4096"),
     "s_per_iteration": per_it, "train_wall_s": wall, "train_iterations": iters,
     "s_per_iteration_incl_setup": wall / iters}
s["projected_paper_run_h"] = (per_it or wall / iters) * 30000 / 3600
json.dump(s, open(f"{out}/summary.json", "w"), indent=1)
print(json.dumps(s, indent=1))
EOF
