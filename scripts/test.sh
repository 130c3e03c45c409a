#!/usr/bin/env bash
# Set everything up (idempotent) and run the whole test suite: ruff, then pytest.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$repo/scripts/setup.sh"
venv="${HANDSHADOW_VENV:-$repo/.venv}"
cd "$repo"
export HF_HUB_OFFLINE=1 HF_DATASETS_OFFLINE=1 WANDB_MODE=disabled
"$venv/bin/ruff" check .
"$venv/bin/python" -m pytest "$@"
