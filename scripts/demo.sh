#!/usr/bin/env bash
# Set everything up (idempotent), then convert the built-in sample recording into a
# LeRobotDataset under outputs/sample and print its quality report.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$repo/scripts/setup.sh"
venv="${HANDSHADOW_VENV:-$repo/.venv}"
cd "$repo"
export HF_HUB_OFFLINE=1
"$venv/bin/python" -m lerobot_handshadow.convert --sample --repo-id local/handshadow_sample \
  --root outputs/sample --overwrite "$@"
