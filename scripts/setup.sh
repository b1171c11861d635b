#!/usr/bin/env bash
# Idempotent set-up: installs only what is missing.
#  - Debian packages for headless rendering and a virtual display (as root; otherwise names them)
#  - a Python venv in .venv with torch==2.13.0, the libtorch that tch links against
#  - the .libtorch link that .cargo/config.toml points LIBTORCH at
#  - the Python package's build and test tools in .venv (maturin, Gymnasium, pytest, PyBullet, MuJoCo)
set -euo pipefail
cd "$(dirname "$0")/.."

TORCH_VERSION=2.13.0
# The Python package is built by maturin and used with Gymnasium; its tests use pytest, and the
# URDF round trip PyBullet and MuJoCo.
PYTHON_PACKAGES=(maturin==1.9.6 gymnasium==1.4.0 pytest==9.2.0 pybullet==3.2.7 mujoco==4.2.0)
PACKAGES=(mesa-vulkan-drivers libvulkan1 xvfb xauth)

missing=()
for p in "${PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
    if [[ $(id -u) -eq 0 ]]; then
        echo "setup: installing ${missing[*]}"
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
    else
        echo "setup: missing Debian packages: ${missing[*]}" >&2
        echo "setup: install them with: sudo apt-get install -y --no-install-recommends ${missing[*]}" >&2
    fi
fi

if [[ ! -f .venv/.torch-$TORCH_VERSION ]]; then
    echo "setup: creating .venv with torch==$TORCH_VERSION (about 3 GB of wheels, once)"
    python3 -m venv .venv
    .venv/bin/python -m pip install -q --upgrade pip
    .venv/bin/python -m pip install -q "torch==$TORCH_VERSION"
    touch ".venv/.torch-$TORCH_VERSION"
fi

torch_dir=$(.venv/bin/python -c 'import os, torch; print(os.path.dirname(torch.__file__))' 2>/dev/null | tail -n1)
if [[ -z "$torch_dir" || ! -f "$torch_dir/lib/libtorch_cpu.so" ]]; then
    echo "setup: torch in .venv is broken; remove .venv and run again" >&2
    exit 1
fi
if [[ "$(readlink .libtorch 2>/dev/null)" != "$torch_dir" ]]; then
    ln -sfn "$torch_dir" .libtorch
fi

test_marker=".venv/.python-tests-$(printf '%s\n' "${PYTHON_PACKAGES[@]}" | md5sum | cut -c1-8)"
if [[ ! -f $test_marker ]]; then
    echo "setup: installing ${PYTHON_PACKAGES[*]} into .venv (the Python package and its tests, once)"
    .venv/bin/python -m pip install -q --only-binary=:all: "${PYTHON_PACKAGES[@]}"
    touch "$test_marker"
fi
