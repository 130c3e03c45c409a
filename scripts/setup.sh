#!/usr/bin/env bash
# One-time (and idempotent) set-up on a fresh machine: a Python >= 3.12 venv with everything,
# MediaPipe installed without clobbering OpenCV, and the MediaPipe hand model provisioned.
# A second run with nothing changed returns in seconds.
#   HANDSHADOW_VENV   venv location (default: <repo>/.venv)
#   HANDSHADOW_PYTHON interpreter to use (default: the newest python >= 3.12 found)
#   HANDSHADOW_CACHE  model cache (default: ~/.cache/lerobot_handshadow)
#   HANDSHADOW_LEROBOT LeRobot version spec (default: ">=0.7,<0.8", the newest 0.7.x; "==0.6.1" works too)
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${HANDSHADOW_VENV:-$repo/.venv}"
mediapipe_req="mediapipe==1.2.3"
lerobot_req="lerobot[dataset,training,feetech,hardware]${HANDSHADOW_LEROBOT:->=0.7,<0.8}"
# System libraries: FFmpeg's shared libraries for torchcodec (LeRobot's video decoder; without
# them every LeRobotDataset load prints a traceback and lerobot-info / StreamingLeRobotDataset
# fail) and libusb for the RealSense SDK.
system_pkgs=(ffmpeg libusb-1.0-0)

missing_system_packages() {
  local p
  for p in "${system_pkgs[@]}"; do
    dpkg-query -W -f='${db:Status-Status}' "$p" 2>/dev/null | grep -qx installed || echo "$p"
  done
}

if command -v dpkg-query >/dev/null; then
  mapfile -t missing < <(missing_system_packages)
  if (( ${#missing[@]} )) && [[ "$(id -u)" == 0 ]] && command -v apt-get >/dev/null; then
    echo "setup: installing ${missing[*]} (Debian packages)"
    { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null; } \
      || echo "setup: apt-get could not install ${missing[*]}; LeRobot's video decoding needs them" >&2
  elif (( ${#missing[@]} )); then
    echo "setup: LeRobot's video decoding needs FFmpeg's libraries: run 'sudo apt-get install ${missing[*]}'" >&2
  fi
elif ! command -v ffmpeg >/dev/null; then
  echo "setup: LeRobot's video decoding needs FFmpeg's shared libraries (4 to 7) and libusb: install them" >&2
fi

is_new_enough() { "$1" -c 'import sys; sys.exit(sys.version_info < (3, 12))' 2>/dev/null; }

find_python() {
  local c
  if [[ -n "${HANDSHADOW_PYTHON:-}" ]]; then echo "$HANDSHADOW_PYTHON"; return; fi
  # The oldest supported version first: it has wheels for every dependency (3.12 is the tested one).
  for c in python3.12 python3.13 python3.14 python3 python; do
    if command -v "$c" >/dev/null && is_new_enough "$(command -v "$c")"; then command -v "$c"; return; fi
  done
  # pyenv / uv / system installs that are not on PATH
  for c in $(ls -d "${PYENV_ROOT:-$HOME/.pyenv}"/versions/3.1[2-9]*/bin/python3 \
                  "$HOME"/.local/share/uv/python/cpython-3.1[2-9]*/bin/python3 \
                  /usr/local/bin/python3.1[2-9] /usr/bin/python3.1[2-9] 2>/dev/null | sort -V); do
    if is_new_enough "$c"; then echo "$c"; return; fi
  done
  echo "error: no Python >= 3.12 found (LeRobot >= 0.5 needs it); set HANDSHADOW_PYTHON" >&2
  exit 1
}

stamp="$venv/.handshadow-setup"
want="$( (cat "$repo/pyproject.toml" "$repo/scripts/setup.sh"; echo "$lerobot_req") | sha256sum | cut -d' ' -f1)"
if [[ -f "$stamp" && "$(cat "$stamp")" == "$want" ]] \
   && "$venv/bin/python" -m lerobot_handshadow.convert.hands.hand_model --check >/dev/null 2>&1; then
  echo "setup: up to date ($venv)"
  exit 0
fi

if [[ ! -x "$venv/bin/python" ]]; then
  py="$(find_python)"
  echo "setup: creating $venv with $py ($("$py" --version))"
  "$py" -m venv "$venv"
fi
pip=("$venv/bin/python" -m pip --disable-pip-version-check)
echo "setup: installing lerobot_handshadow and its dependencies (first time: several minutes)"
# The newest LeRobot the package supports (pip would otherwise keep an older one it finds).
"${pip[@]}" install -q -e "$repo[dev,viz]" "$lerobot_req"
# mediapipe pins opencv-contrib-python, which would overwrite opencv-python-headless's cv2:
# install it alone; its real runtime dependencies are in pyproject.toml.
"${pip[@]}" install -q --no-deps "$mediapipe_req"
"$venv/bin/python" -c 'import cv2, mediapipe, lerobot, pybullet, rosbags'
echo "setup: provisioning the MediaPipe hand model"
"$venv/bin/python" -m lerobot_handshadow.convert.hands.hand_model
echo "$want" > "$stamp"
echo "setup: done ($venv)"
