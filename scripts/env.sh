# Sourced by scripts/run.sh and scripts/test.sh: where things are, and a quiet, loud-on-failure
# Vulkan setup (a missing driver must fail, not fall back to GL).
export AGV_VENV=${AGV_VENV:-/var/tmp/agv-venv}
export AGV_RERUN=${AGV_RERUN:-$AGV_VENV/bin/rerun}
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-/var/tmp/agv-target}
export WGPU_BACKEND=${WGPU_BACKEND:-vulkan}
if [ -z "${XDG_RUNTIME_DIR:-}" ] || [ ! -d "${XDG_RUNTIME_DIR}" ]; then
    export XDG_RUNTIME_DIR=/tmp/agv-xdg-$(id -u)
    mkdir -p "$XDG_RUNTIME_DIR" && chmod 700 "$XDG_RUNTIME_DIR"
fi
