#!/bin/sh
# Installs every system dependency from Debian bookworm's packages (idempotent, no prompts).
# The single list: the Dockerfile runs this same script.  (python3-escript runs the original authors' code in
# benchmarks/vs_original.py only; no demo or test needs it.)
set -eu
PACKAGES="python3-dolfinx yade python3-mpi4py python3-h5py python3-meshio python3-numpy
python3-matplotlib python3-pytest python3-pytest-xdist python3-pyflakes python3-gmsh python3-tqdm python3-venv python3-setuptools python3-wheel paraview xvfb
python3-escript"
missing=""
for p in $PACKAGES; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
done
if [ -n "$missing" ]; then
    SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
    echo "installing:$missing"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq $missing
fi
