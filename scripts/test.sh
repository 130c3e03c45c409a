#!/usr/bin/env bash
# Set everything up (idempotent) and run the whole test suite: ruff, then pytest.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$repo/scripts/setup.sh"
# The distributed conversion's Slurm test starts a single-node Slurm on localhost (Debian's
# slurm-wlm daemons); without root or apt it skips with its reason.
if [[ "$(id -u)" == 0 ]] && command -v apt-get >/dev/null && [[ ! -x /usr/sbin/slurmctld ]]; then
  echo "test: installing slurmctld, slurmd and munge for the Slurm test"
  { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurmctld slurmd slurm-client munge; } \
    >/dev/null 2>&1 || echo "test: could not install Slurm; its test will skip"
fi
venv="${HANDSHADOW_VENV:-$repo/.venv}"
cd "$repo"
export HF_HUB_OFFLINE=1 HF_DATASETS_OFFLINE=1 WANDB_MODE=disabled
"$venv/bin/ruff" check .
"$venv/bin/python" -m pytest "$@"
