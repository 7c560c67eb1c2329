#!/usr/bin/env bash
# Set up sofntsm-hil on a fresh Debian/Ubuntu machine: the system packages it builds with (a C
# compiler and CMake for the plant FMU, venv for Python), then the project with all its extras (test,
# URDF models, Rerun traces, reports, the Dask and Ray study engines, Optuna tuning) in ./.venv, then
# the plant FMU. Safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."

missing=()
command -v cc >/dev/null || missing+=(gcc libc6-dev)
command -v cmake >/dev/null || missing+=(cmake)
command -v python3 >/dev/null || missing+=(python3)
python3 -c 'import venv, ensurepip' 2>/dev/null || missing+=(python3-venv)
if [ ${#missing[@]} -gt 0 ]; then
    sudo=""
    [ "$(id -u)" -eq 0 ] || sudo="sudo"
    $sudo apt-get update -q
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

python3 -c 'import sys; sys.exit(sys.version_info < (3, 11))' || {
    echo "sofntsm-hil needs Python >= 3.11 (found $(python3 --version))" >&2
    exit 1
}
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e '.[test,urdf,rerun,report,study-dask,study-ray,study-tune]'
.venv/bin/sofntsm fmu build --fmi 3 >/dev/null
.venv/bin/sofntsm fmu build --fmi 2 >/dev/null
echo "sofntsm-hil installed in .venv"
