#!/usr/bin/env bash
# Installs the external oracles the interoperability tests and benchmarks compare against:
# Radiance's BSDF tools (checkBSDF, pabopto2bsdf, bsdf2klems, bsdf2ttree) from the `pyradiance`
# wheel. Nothing of them is kept in the repository.
set -euo pipefail
PYTHON=${GONIO_PYTHON:-python3}
if ! "$PYTHON" -c "import pyradiance" 2>/dev/null; then
    "$PYTHON" -m pip install --quiet --disable-pip-version-check "pyradiance==1.3.1"
fi
"$PYTHON" "$(dirname "$0")/../tests/oracle/radiance.py" available
echo "Radiance oracle ready: $("$PYTHON" -c 'import pyradiance, os; print(os.path.dirname(pyradiance.__file__))')"
