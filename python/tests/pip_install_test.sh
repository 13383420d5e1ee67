#!/usr/bin/env bash
# `pip install SOURCE_DIR` into a fresh virtual environment, as a Python user
# would (pyproject.toml, scikit-build-core), then everything from that venv
# alone: `import imbue` stepping an environment, the venv's `imbue` command
# training, evaluating and plotting a short run with the configs it installed.
#
#   python/tests/pip_install_test.sh SOURCE_DIR
#
# The venv is made from Debian's /usr/bin/python3 (docs/python.md) without
# --system-site-packages: pip brings numpy, the package's one dependency, from
# PyPI. `imbue plot` runs /usr/bin/python3 itself, with Debian's matplotlib.
# Exits 77 (skipped), saying why, where PyPI or a build requirement cannot be
# reached. The whole module is built once: CMAKE_BUILD_PARALLEL_LEVEL is nproc
# unless set.
set -euo pipefail

if [ $# -ne 1 ]; then
  echo "usage: $0 SOURCE_DIR" >&2
  exit 2
fi
src=$(cd "$1" && pwd)
python=/usr/bin/python3
skip=77
work=$(mktemp -d "${TMPDIR:-/tmp}/imbue-pip-install.XXXXXX")
trap 'rm -rf "$work"' EXIT
export PIP_NO_INPUT=1 PIP_DISABLE_PIP_VERSION_CHECK=1
export CMAKE_BUILD_PARALLEL_LEVEL=${CMAKE_BUILD_PARALLEL_LEVEL:-$(nproc)}
unset IMBUE_PLOT_SCRIPT PYTHONPATH

if [ ! -x "$python" ]; then
  echo "pip_install_test: skipped: $python not found (scripts/install-deps.sh installs it)"
  exit $skip
fi
if ! "$python" -m venv "$work/venv" > "$work/venv.log" 2>&1; then
  cat "$work/venv.log"
  echo "pip_install_test: skipped: $python -m venv failed (is python3-venv installed?)"
  exit $skip
fi
venv=$work/venv

# The build requirements, as pyproject.toml names them: fetched once here, so that
# an unreachable PyPI is a skip and not a failed build.
mapfile -t requires < <("$python" -c '
import sys, tomllib
with open(sys.argv[1], "rb") as f:
    print("\n".join(tomllib.load(f)["build-system"]["requires"]))' "$src/pyproject.toml")
if ! "$venv/bin/pip" download --quiet --no-deps --timeout 30 --retries 1 --dest "$work/probe" "${requires[@]}" \
    > "$work/probe.log" 2>&1; then
  tail -n 5 "$work/probe.log"
  echo "pip_install_test: skipped: pip cannot fetch the build requirements (${requires[*]}): is PyPI reachable?"
  exit $skip
fi

echo "== pip install $src (CMAKE_BUILD_PARALLEL_LEVEL=$CMAKE_BUILD_PARALLEL_LEVEL)"
start=$SECONDS
if ! "$venv/bin/pip" install --config-settings=build-dir="$work/build" "$src" > "$work/install.log" 2>&1; then
  tail -n 40 "$work/install.log"
  echo "pip_install_test: pip install failed"
  exit 1
fi
echo "pip install took $((SECONDS - start)) s"

# Nothing below may come from the source tree: run from the work folder, with the
# venv's own files.
cd "$work"
site=$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["platlib"])')
for installed in "$site/imbue/__init__.py" "$venv/bin/imbue" "$venv/share/imbue/python/imbue_plot.py" \
    "$venv/share/imbue/python/imbue_report_plot.py" "$venv/share/imbue/python/imbue_figures/plot.py" \
    "$venv/share/imbue/configs/paper-single.toml"; do
  [ -e "$installed" ] || { echo "pip install did not install ${installed#"$venv"/}"; exit 1; }
done
compiled=("$site"/imbue/_imbue*.so)
[ -e "${compiled[0]}" ] || { echo "pip install did not install the compiled module imbue/_imbue"; exit 1; }

echo "== import imbue"
"$venv/bin/python" - "$venv" <<'PY'
import os
import sys

import numpy as np

import imbue

venv = os.path.realpath(sys.argv[1])
assert os.path.realpath(imbue.__file__).startswith(venv + os.sep), imbue.__file__
assert "grid" in imbue.env_kinds(), imbue.env_kinds()
env = imbue.make_env("grid")
observations, _ = env.reset(seed=1)
steps = 0
while env.agents and steps < 100:
    observations, rewards, terminations, truncations, _ = env.step({a: 1 for a in env.agents})
    steps += 1
assert steps > 0 and set(rewards) == set(env.possible_agents), rewards
vector = imbue.VectorEnv("grid", num_envs=8)
vector.reset(seed=1)
_, vector_rewards, _, _ = vector.step(np.ones((8, 1), dtype=np.int32))
assert vector_rewards.shape == (8, 1), vector_rewards.shape
print(f"imbue {imbue.__file__}: grid stepped {steps} times, numpy {np.__version__}")
PY

echo "== imbue --help"
PATH="$venv/bin:$PATH" imbue --help > "$work/help.txt"
grep -q train "$work/help.txt" || { cat "$work/help.txt"; echo "imbue --help does not list train"; exit 1; }

echo "== imbue train, eval, plot"
"$venv/bin/imbue" train "$venv/share/imbue/configs/paper-single.toml" --set train.iterations=20 --out R -q
"$venv/bin/imbue" eval R --episodes 50 > /dev/null
"$venv/bin/imbue" plot R
"$python" "$src/python/tests/check_figures.py" R/figures --agents 1
echo "pip install: OK"
