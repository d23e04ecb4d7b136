#!/usr/bin/env bash
# A separate venv for PlaCo 0.10.2 and its own Pinocchio (3.8), next to the project's
# (which has Pinocchio 4.1): the two cannot share one interpreter.
#
#   bash benchmarks/placo/setup_venv.sh [VENV]        # default /tmp/placo-venv
#
# placo's wheel pins its C++ dependencies loosely and pulls meshcat / ischedule (viewer
# only), so it is installed without dependencies, then the libraries its placo.so links
# against are installed at the versions it was built with.
set -euo pipefail
venv="${1:-/tmp/placo-venv}"
python="${PYTHON:-python3}"

"$python" -m venv "$venv"
"$venv/bin/pip" install --quiet --upgrade pip
"$venv/bin/pip" install --quiet --no-deps 'placo==0.10.2' 'example-robot-data==6.0.0'
"$venv/bin/pip" install --quiet cmeel 'pin==3.8.0' rhoban-cmeel-jsoncpp 'cmeel-urdfdom==4.0.1' \
    'cmeel-tinyxml2==10.0.0' jrl-cmakemodules numpy
# (pip warns that placo "requires ischedule, meshcat": only its viewer helpers do.)

OMP_NUM_THREADS=1 "$venv/bin/python" - <<'PY'
import pinocchio
import placo

assert hasattr(placo, "DynamicsSolver"), "placo has no DynamicsSolver"
print(f"placo OK: {placo.__file__}, pinocchio {pinocchio.__version__}")
PY
