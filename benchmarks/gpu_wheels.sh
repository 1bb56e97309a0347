#!/usr/bin/env bash
# Prepares .whl/ (git-ignored through .git/info/exclude) with the wheels a GPU machine of the
# device tool lacks for this project: mujoco, mujoco-mjx, trimesh and mujoco's own needs, for
# its Python (3.12, x86-64). Its jax, jaxlib, flax, optax, numpy, scipy, networkx, tqdm, pillow,
# imageio and matplotlib are used as they are there (docs/simulation.md, "The GPU check").
#
#   bash benchmarks/gpu_wheels.sh [python-version]
#
# Then call the device tool with carry [".whl"] and: bash benchmarks/gpu_check.sh
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${1:-3.12}
DIR=.whl
grep -qxF "/$DIR/" .git/info/exclude 2>/dev/null || echo "/$DIR/" >> .git/info/exclude
mkdir -p "$DIR"
python3 -m pip download -q --no-deps --only-binary=:all: --python-version "$PY" \
  --implementation cp --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 \
  --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 --platform manylinux1_x86_64 \
  -d "$DIR" mujoco==3.17.0 mujoco-mjx==3.17.0 trimesh==5.2.4 glfw==2.11.1 pyopengl==4.0.0 \
  websockets==15.0.1
wheels=$(du -sk "$DIR" | cut -f1)
tree=$( (git ls-files -z; git ls-files -z --others --exclude-standard) | du -ck --files0-from=- 2>/dev/null | tail -1 | cut -f1)
total=$((wheels + tree))
echo "wheels ${wheels} KiB + working tree ${tree} KiB = ${total} KiB (the device tool carries 65536 KiB)"
ls -1 "$DIR"
if [ "$total" -gt 65536 ]; then echo "too large for the device tool" >&2; exit 1; fi
