#!/usr/bin/env bash
# Installs the Python package (cmake --install) into a fresh virtual
# environment made with Debian's python3 and uses it from there: no
# PYTHONPATH, no source tree.
set -euo pipefail
build=$1
source_dir=$2
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

/usr/bin/python3 -m venv --system-site-packages "$work/venv"
cmake --install "$build" --prefix "$work/venv" > "$work/install.log"
cd "$work"
"$work/venv/bin/python" - "$source_dir" <<'PY'
import os
import sys

import imbue

source_dir = sys.argv[1]
assert os.path.realpath(imbue.__file__).startswith(os.path.realpath(sys.prefix)), imbue.__file__
env = imbue.make_env("spread", agents=3)
observations, _ = env.reset(seed=1)
assert observations["agent_0"].shape == (18,)
run = imbue.train(os.path.join(source_dir, "configs", "paper-single.toml"),
                  overrides={"train.iterations": 5, "train.checkpoint_interval": 5}, out="run", progress=False)
assert run.outcome["iteration"] == 5
report = imbue.evaluate("run", episodes=5)
assert report["episodes"] == 5
print("installed package at", os.path.dirname(imbue.__file__), "works")
PY
