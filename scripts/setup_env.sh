#!/usr/bin/env bash
# Creates .venv with everything the project needs. Idempotent: a stamp file skips a finished install.
# PyTorch: an explicit, pinned CPU-friendly torch is installed first (on this kind of machine
# `pip install torch==2.13.0` takes the CPU build from local disk); the package itself only asks
# for torch>=2.2, so elsewhere it is an ordinary dependency. Override with TORCH_SPEC=...
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
TORCH_SPEC=${TORCH_SPEC:-torch==2.13.0}
STAMP=.venv/.installed
if [ -f "$STAMP" ] && [ "$STAMP" -nt pyproject.toml ]; then exit 0; fi
[ -d .venv ] || "$PY" -m venv .venv
.venv/bin/pip install -q --upgrade pip
.venv/bin/pip install -q "$TORCH_SPEC"
.venv/bin/pip install -q -e ".[test]"
# Open3D's wheel links libusb-1.0 (and libGL/libgomp), absent from slim Debian images.
if ! .venv/bin/python -c "import open3d" >/dev/null 2>&1; then
  if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null; then
    echo "installing system libraries Open3D needs (libusb-1.0-0 libgl1 libgomp1)"
    (apt-get update -qq && apt-get install -y -qq libusb-1.0-0 libgl1 libgomp1) >/dev/null
  else
    echo "Open3D cannot load: install libusb-1.0-0, libgl1 and libgomp1 with your package manager" >&2
    exit 1
  fi
fi
.venv/bin/python -c "import torch, open3d, pybullet, pinocchio, cv2; print('environment ok: torch', torch.__version__)"
touch "$STAMP"
