#!/usr/bin/env bash
# Installs the external oracles the interoperability tests and benchmarks compare against:
# Radiance's BSDF tools (checkBSDF, pabopto2bsdf, bsdf2klems, bsdf2ttree, rtrace) from the
# `pyradiance` wheel, WINDOW's calculation engine from the `pywincalc` wheel, and xmllint
# (Debian's libxml2-utils) to validate files against the LBNL schema, and schemathesis, which
# judges the service's OpenAPI document against the running service. Nothing of them is kept in
# the repository. Chromium and chromedriver (Debian's chromium and chromium-driver) run the web
# console's browser test.
set -euo pipefail
PYTHON=${GONIO_PYTHON:-python3}
here="$(dirname "$0")"
pip_install() {
    "$PYTHON" -m pip install --quiet --disable-pip-version-check "$@"
}
if ! "$PYTHON" -c "import pyradiance" 2>/dev/null; then
    pip_install "pyradiance==1.3.1"
fi
if ! "$PYTHON" -c "import pywincalc" 2>/dev/null; then
    pip_install "pywincalc==3.3.1"
fi
if ! command -v schemathesis >/dev/null; then
    pip_install "schemathesis==4.32.5"
fi
if ! command -v xmllint >/dev/null; then
    if command -v apt-get >/dev/null; then
        export DEBIAN_FRONTEND=noninteractive
        apt-get install -y -q libxml2-utils >/dev/null 2>&1 \
            || { apt-get update -q >/dev/null && apt-get install -y -q libxml2-utils >/dev/null; }
    fi
    command -v xmllint >/dev/null || { echo "xmllint (libxml2-utils) could not be installed" >&2; exit 1; }
fi
if ! command -v chromedriver >/dev/null || ! command -v chromium >/dev/null; then
    if command -v apt-get >/dev/null; then
        export DEBIAN_FRONTEND=noninteractive
        apt-get install -y -q chromium chromium-driver >/dev/null 2>&1 \
            || { apt-get update -q >/dev/null && apt-get install -y -q chromium chromium-driver >/dev/null; }
    fi
    command -v chromedriver >/dev/null || { echo "chromium-driver could not be installed" >&2; exit 1; }
fi
"$PYTHON" "$here/../tests/oracle/radiance.py" available
"$PYTHON" "$here/../tests/oracle/wincalc.py" available
echo "Radiance oracle ready: $("$PYTHON" -c 'import pyradiance, os; print(os.path.dirname(pyradiance.__file__))')"
echo "WINDOW oracle ready: pywincalc $("$PYTHON" -c 'import importlib.metadata as m; print(m.version("pywincalc"))')"
echo "Schema validator ready: $(xmllint --version 2>&1 | head -n1)"
echo "API tester ready: $(schemathesis --version 2>&1 | head -n1)"
echo "Browser ready: $(chromedriver --version 2>&1 | head -n1)"
