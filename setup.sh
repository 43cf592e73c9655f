#!/usr/bin/env bash
# One-command set-up on a fresh Debian machine (idempotent: a second run takes seconds).
#  1. Debian packages: yade (on /usr/bin/python3), liggghts + libliggghts3 (the fast engine) + openmpi-bin (its --ranks N), python3-h5py, EGL/Mesa for off-screen pyvista
#     and ParaView (pvbatch) + Xvfb, for the real-client test of the VTK/XDMF outputs (SCREENFLOW_PARAVIEW=0 skips them)
#  2. .venv from the default python3 with the project (editable) + test extras, pinned by
#     constraints.txt so a fresh machine gets what was tested.
set -euo pipefail
cd "$(dirname "$0")"

APT_PKGS=(yade liggghts libliggghts3 openmpi-bin python3-h5py python3-numpy libegl1 libgl1 libgl1-mesa-dri libosmesa6 libxrender1)
# ParaView (pvbatch) + Xvfb for tests/test_paraview.py (~300 MB, ~75 s here; its tests ~1 min):
# the outputs meant for ParaView are opened by ParaView.  SCREENFLOW_PARAVIEW=0 leaves it out (those tests then skip, saying why).
if [ "${SCREENFLOW_PARAVIEW:-1}" = "1" ]; then APT_PKGS+=(paraview python3-paraview xvfb xauth); fi
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi

missing=()
for p in "${APT_PKGS[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
    echo "setup.sh: installing Debian packages: ${missing[*]}"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
/usr/bin/python3 -c "import numpy, h5py" || { echo "setup.sh: /usr/bin/python3 lacks numpy/h5py" >&2; exit 1; }
ls /usr/lib/*-linux-gnu/yade-double/py/yade/__init__.py >/dev/null 2>&1 || {
    echo "setup.sh: YADE's Python modules not found after installing 'yade'" >&2; exit 1; }

PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    echo "setup.sh: creating .venv with $($PY --version)"
    "$PY" -m venv .venv
fi
stamp=.venv/.screenflow-installed
hash=$(cat pyproject.toml constraints.txt | sha256sum | cut -c1-16)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$hash" ] || ! .venv/bin/python -c "import screenlib, screenflow.cli, postproc, pyvista, scipy, pytest, hypothesis" 2>/dev/null; then
    echo "setup.sh: installing screenflow (editable) into .venv"
    .venv/bin/python -m pip install -q --upgrade pip
    .venv/bin/python -m pip install -q -c constraints.txt -e ".[test]"
    echo "$hash" > "$stamp"
fi
echo "setup.sh: ready ($(.venv/bin/python -c 'import numpy, vtk; print("numpy", numpy.__version__, "vtk", vtk.vtkVersion.GetVTKVersion())'); YADE $(dpkg-query -W -f='${Version}' yade))"
