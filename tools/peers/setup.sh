#!/usr/bin/env bash
# Makes tools/peers/.venv with the pinned peers of requirements.txt (numpy, SciPy,
# scikit-learn, pyceres). pyceres is installed last and on its own: if it has no wheel for this
# Python, the rest still installs and run.py skips the Ceres column.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
venv="$here/.venv"
python="${PYTHON:-python3}"
if [ ! -x "$venv/bin/python" ]; then
    "$python" -m venv "$venv"
fi
"$venv/bin/pip" install --quiet --upgrade pip
grep -v '^pyceres' "$here/requirements.txt" > "$venv/requirements-core.txt"
"$venv/bin/pip" install --quiet --only-binary=:all: -r "$venv/requirements-core.txt"
if ! "$venv/bin/pip" install --quiet --only-binary=:all: "$(grep '^pyceres' "$here/requirements.txt")"; then
    echo "setup.sh: pyceres did not install (no wheel for $("$venv/bin/python" -V)); the Ceres column will be empty" >&2
fi
"$venv/bin/python" -c 'import numpy, scipy, sklearn; print("numpy", numpy.__version__, "scipy", scipy.__version__, "scikit-learn", sklearn.__version__)'
"$venv/bin/python" -c 'import pyceres; print("pyceres", getattr(pyceres, "__version__", "?"))' || true
