#!/usr/bin/env bash
# Create .venv and install primal with everything the pipeline and the tests need.
# The pinned CPU torch goes first: an unpinned one would pull a multi-GB CUDA build.
set -euo pipefail
cd "$(dirname "$0")"
PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
. .venv/bin/activate
python -m pip install -q --upgrade pip
python -m pip install -q "torch==${TORCH_VERSION:-2.13.0}"
python -m pip install -q -e ".[dev,smplx,slurm,render,demo,browser,onnx]"
python -m primal.web_libs || echo "warning: three.js / vega not fetched: the tests that need them skip" >&2
echo "primal installed in .venv (torch $(python -c 'import torch; print(torch.__version__)'))"
