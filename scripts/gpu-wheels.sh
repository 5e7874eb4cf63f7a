#!/usr/bin/env bash
# Download, as Python 3.12 x86-64 wheels, the packages this project needs that the
# CUDA image of the GPU machines lacks (it has jax 0.11.2 + CUDA, numpy, scipy,
# optax, absl-py, etils, matplotlib, pandas, pyarrow, rich, tqdm, typer, pyyaml).
# Usage: scripts/gpu-wheels.sh DIR [EXTRA==VERSION ...]
# There: python3 -m pip install -q --no-index --no-deps --target /tmp/site DIR/*.whl
#        && export PYTHONPATH=/tmp/site
set -eu
dir=${1:?usage: scripts/gpu-wheels.sh DIR [EXTRA==VERSION ...]}; shift || true
mkdir -p "$dir"
plat="--platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 --platform manylinux1_x86_64 --platform any"
python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp $plat -d "$dir" \
  mujoco==4.0.1 mujoco-core==4.0.1 mujoco-studio==4.0.1 mujoco-mjx==3.17.0 trimesh==4.8.3 glfw pyopengl jaxopt==0.8.5 flatbuffers==26.12.11 filelock==4.7.0 "$@"
ls -la "$dir"; du -sh "$dir"
