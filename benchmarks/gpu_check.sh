#!/usr/bin/env bash
# The GPU check, one command on a fresh GPU machine of the device tool (under 8 minutes):
#
#   device run, carry [".whl"] (made here by benchmarks/gpu_wheels.sh):
#     bash benchmarks/gpu_check.sh
#
# 1. installs the carried wheels whose package that machine lacks (its own CUDA jax is kept);
# 2. tests/test_backend_agreement.py for hook and center_of_mass, MJX on the GPU;
# 3. rollout throughput of the hook push at batch 256, 1024 and 4096: MJX vmapped on the GPU
#    (chunks of 1024) against native MuJoCo on all of the machine's cores;
# 4. auto's calibration on the GPU (python -m mjx_tamp.sim.calibrate), then, time permitting,
#    whether MJX executables can be written to JAX's persistent cache there (--cache-test).
# Rows go to $OUT (the device tool's output folder) or benchmarks/results/gpu_check/, with the
# log; each step has its own time limit, and a failed step does not stop the next.
set -uo pipefail
cd "$(dirname "$0")/.."
DEST=${OUT:-benchmarks/results/gpu_check}
mkdir -p "$DEST"
LOG="$DEST/gpu_check.log"
exec > >(tee -a "$LOG") 2>&1
export PYTHONUNBUFFERED=1 JAX_PLATFORMS=${JAX_PLATFORMS:-cuda,cpu} MUJOCO_GL=${MUJOCO_GL:-egl}
export MJX_TAMP_CALIBRATION="$DEST/backend_calibration.json"
export MJX_TAMP_JAX_CACHE=${MJX_TAMP_JAX_CACHE:-/tmp/mjx_tamp_jax_cache}
PY=${PYTHON:-python3}
start=$(date +%s)
step() { echo; echo "== [$(( $(date +%s) - start )) s] $*"; }

step "install the carried wheels where missing"
site=/tmp/mjx_tamp_site
mkdir -p "$site"
need=()
for whl in .whl/*.whl; do
  [ -e "$whl" ] || { echo "no .whl/ carried (run benchmarks/gpu_wheels.sh, carry .whl)"; break; }
  name=$(basename "$whl" | cut -d- -f1 | tr 'A-Z' 'a-z')
  case "$name" in mujoco_mjx) mod=mujoco.mjx ;; pyopengl) mod=OpenGL ;; *) mod=$name ;; esac
  if "$PY" -c "import importlib.util as u, sys; sys.exit(u.find_spec('$mod') is None)" 2>/dev/null
  then echo "present: $mod"; else need+=("$whl"); fi
done
if [ ${#need[@]} -gt 0 ]; then
  "$PY" -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target "$site" "${need[@]}" \
    && echo "installed: ${need[*]}"
fi
export PYTHONPATH="$site:$PWD${PYTHONPATH:+:$PYTHONPATH}"
"$PY" - <<'PY'
import jax, mujoco, numpy
print("python", __import__("sys").version.split()[0], "jax", jax.__version__, "jaxlib",
      __import__("jaxlib").__version__, "mujoco", mujoco.__version__, "numpy", numpy.__version__)
print("devices", jax.devices())
import envs  # noqa: F401  (the project imports)
from mjx_tamp.sim.rollout import choose_backend
print("auto without a batch:", choose_backend("auto"))
PY

step "backend agreement, hook and center_of_mass, MJX on the GPU"
timeout 240 "$PY" -m pytest -q -x -p no:cacheprovider tests/test_backend_agreement.py \
  -k "hook or center_of_mass" --junitxml="$DEST/agreement.xml"
echo "agreement rc=$?"

step "rollout throughput: MJX vmapped on the GPU vs native on $(nproc) cores"
timeout 200 "$PY" benchmarks/rollout_throughput.py --envs hook --batches 256,1024,4096 \
  --mjx-chunk 1024 --mjx-max-batch 4096 --batching vmap --no-warm --variant gpu_check \
  --out "$DEST/rollout_throughput.jsonl"
echo "throughput rc=$?"

step "auto's calibration on this machine"
timeout 90 "$PY" -m mjx_tamp.sim.calibrate --env hook
echo "calibration rc=$?"

left=$(( 460 - ($(date +%s) - start) ))
if [ "$left" -gt 60 ]; then
  step "persistent-cache write of MJX executables (cold, then warm) in fresh processes"
  timeout "$left" "$PY" benchmarks/rollout_throughput.py --cache-test --envs hook \
    --variant gpu_check --out "$DEST/rollout_throughput.jsonl"
  echo "cache test rc=$?"
fi
step "done; files in $DEST"
ls -la "$DEST"
