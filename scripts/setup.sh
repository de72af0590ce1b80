#!/usr/bin/env bash
# Installs what agv's tests need beyond the Rust toolchain, on Debian (as root, or with sudo):
#   - Mesa's lavapipe Vulkan driver (mesa-vulkan-drivers, libvulkan1): the renderer runs on the CPU
#     where there is no GPU,
#   - Xvfb and the X11 client libraries winit opens at run time (xvfb, libx11-xcb1,
#     libxkbcommon-x11-0, libxcursor1, libxrandr2, libxi6): `agv view`'s window is tested on a real
#     X display without a screen,
#   - python3 with venv (for the rerun command-line tool),
#   - rerun-sdk 0.36.3 from PyPI in a virtual environment, which ships the `rerun` CLI that the
#     tests use to verify and compare every recording they write,
#   - ray from PyPI in the same environment: the engine the sweep test shards runs over.
# Idempotent: a second run only checks. The venv lives in $AGV_VENV (default /var/tmp/agv-venv).
set -euo pipefail

RERUN_VERSION=0.36.3
VENV=${AGV_VENV:-/var/tmp/agv-venv}

as_root() {
    if [ "$(id -u)" -eq 0 ]; then "$@"; elif command -v sudo >/dev/null; then sudo "$@"; else
        echo "setup: need root (or sudo) to run: $*" >&2; exit 1
    fi
}

apt_install() {
    local missing=()
    for p in "$@"; do
        dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
    done
    if [ ${#missing[@]} -gt 0 ]; then
        echo "setup: installing ${missing[*]}"
        as_root apt-get update -qq
        DEBIAN_FRONTEND=noninteractive as_root apt-get install -y -qq --no-install-recommends "${missing[@]}"
    fi
}

apt_install mesa-vulkan-drivers libvulkan1
apt_install xvfb libx11-xcb1 libxkbcommon-x11-0 libxcursor1 libxrandr2 libxi6

if ! command -v python3 >/dev/null || ! python3 -c 'import venv, ensurepip' 2>/dev/null; then
    apt_install python3 python3-venv python3-pip
fi

# The version is read whole before grep: `grep -q` closing the pipe early makes rerun panic on
# a broken pipe (harmless, but it prints a backtrace into the log).
if ! "$VENV/bin/rerun" --version 2>/dev/null | grep "rerun-cli $RERUN_VERSION" >/dev/null; then
    echo "setup: installing rerun-sdk $RERUN_VERSION into $VENV"
    python3 -m venv "$VENV"
    "$VENV/bin/pip" install -q --disable-pip-version-check "rerun-sdk==$RERUN_VERSION"
fi
"$VENV/bin/rerun" analytics disable >/dev/null 2>&1 || true

# Ray: the existing distributed engine that tests/sweep.rs runs a sweep's shards on, as a
# local cluster (deploy/ray_sweep.py).
RAY_VERSION=2.61.0
if ! "$VENV/bin/python" -c "import sys, ray; sys.exit(ray.__version__ != '$RAY_VERSION')" 2>/dev/null; then
    echo "setup: installing ray $RAY_VERSION into $VENV"
    "$VENV/bin/pip" install -q --disable-pip-version-check "ray==$RAY_VERSION"
fi
echo "setup: $("$VENV/bin/rerun" --version | sed -n 1p | cut -d" " -f1-2) at $VENV/bin/rerun"

# `scripts/setup.sh --bench`: OpenCV, MuJoCo and matplotlib for the comparison scripts under
# benches/ (MuJoCo renders through EGL on Mesa's llvmpipe, without a display).
if [[ "${1:-}" == "--bench" ]]; then
    apt_install libegl1 libegl-mesa0 libgl1-mesa-dri
fi
if [[ "${1:-}" == "--bench" ]] && ! "$VENV/bin/python" -c 'import cv2, numpy, matplotlib, mujoco' 2>/dev/null; then
    echo "setup: installing opencv-python-headless, mujoco, numpy and matplotlib into $VENV"
    "$VENV/bin/pip" install -q --disable-pip-version-check opencv-python-headless mujoco numpy matplotlib
fi
