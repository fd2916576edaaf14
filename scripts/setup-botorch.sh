#!/usr/bin/env bash
# The Python environment of the peers' comparison (docs/peers.md): BoTorch's preference learning
# (scripts/botorch_baseline.py) and gymnasium's rollouts (scripts/make-pools.py), in a virtual
# environment with pinned versions, from PyPI. Not part of the default test run.
#
#   bash scripts/setup-botorch.sh [VENV]        # default VENV: .venv-peers at the repository root
#
# scripts/peers-requirements.txt pins every package (the versions docs/peers.md's results were
# made with, Python 3.11). PyPI's torch wheel for Linux x86_64 depends on NVIDIA's CUDA runtime
# packages, which come with it (the comparison runs on the CPU all the same): about 3.3 GB to
# download, 6 GB on disk. box2d (LunarLander) is among the pins; gymnasium's rollouts of
# MountainCarContinuous need none of it.
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${1:-.venv-peers}"
start=$(date +%s)
python3 -m venv "$venv"
"$venv/bin/pip" install --quiet -r scripts/peers-requirements.txt
end=$(date +%s)
echo "installed in $((end - start)) s; size on disk: $(du -sh "$venv" | cut -f1)"
"$venv/bin/python" -c 'import torch, botorch, gpytorch, gymnasium; print("torch", torch.__version__, "botorch", botorch.__version__, "gpytorch", gpytorch.__version__, "gymnasium", gymnasium.__version__)'
