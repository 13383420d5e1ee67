#!/usr/bin/env bash
# Makes a virtual environment with PyTorch 2.13 (CPU) and numpy, for timing the
# PyTorch reference under a current PyTorch beside Debian's python3-torch (1.13)
# in scripts/speed-vs-reference.sh. Nothing else in imbue uses it.
# Running it again on a complete environment changes nothing.
#
# Usage: scripts/torch-venv.sh [DIR]   (default: .venv-torch in the repository root)
# Prints the environment's python (an absolute path). The environment is made
# from Debian's /usr/bin/python3 (3.11, as PyTorch 2.13's wheel needs), like
# every other Python path of imbue (docs/python.md); PYTHON=... picks another.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
dir=${1:-$root/.venv-torch}
version=2.13.0
python=$dir/bin/python
if [ ! -x "$python" ]; then
  "${PYTHON:-/usr/bin/python3}" -m venv "$dir" >&2
fi
if ! "$python" -c "import torch, numpy, sys; sys.exit(torch.__version__.split('+')[0] != '$version')" 2> /dev/null; then
  # torch first, pinned and on its own, so that pip takes the CPU wheel its
  # configuration offers (a local wheel directory, or PyTorch's CPU index:
  # PIP_EXTRA_INDEX_URL=https://download.pytorch.org/whl/cpu). A package that
  # depends on torch, installed before it or with it, makes pip resolve torch
  # from that package's requirement, newest first, from PyPI, whose Linux wheel
  # is the multi-GB CUDA build; numpy does not, but goes second all the same.
  "$dir/bin/pip" install -q "torch==$version" >&2
  "$dir/bin/pip" install -q numpy >&2
fi
# What is timed is the CPU build: refuse a CUDA one rather than time it.
if ! "$python" -c "import torch, sys; sys.exit(torch.version.cuda is not None)"; then
  echo "torch-venv: $dir holds a CUDA build of torch; remove it and install the CPU wheel" >&2
  exit 1
fi
"$python" -c "import torch, numpy; print('torch', torch.__version__, 'numpy', numpy.__version__)" >&2
echo "$(cd "$(dirname "$python")" && pwd)/$(basename "$python")"
