#!/usr/bin/env bash
# Generates a Python client from a running service's OpenAPI document with openapi-python-client
# (from PyPI) and calls four of its operations with it: the check that the document is one a
# client generator reads and whose answers the generated models parse.
#
#   scripts/generated-client.sh http://127.0.0.1:8570 "$GONIO_TOKEN"
#
# The token needs the operate scope. The client is written to target/generated-client/.
set -euo pipefail
base=${1:?the service URL}
token=${2:?a token with the operate scope}
PYTHON=${GONIO_PYTHON:-python3}
out="$(dirname "$0")/../target/generated-client"
"$PYTHON" -m pip install --quiet --disable-pip-version-check "openapi-python-client==0.29.1"
rm -rf "$out" && mkdir -p "$out"
curl -fsS "$base/openapi.json" -o "$out/openapi.json"
(cd "$out" && openapi-python-client generate --path openapi.json --meta none --output-path gonio_api)
cd "$out"
GONIO_BASE="$base" GONIO_TOKEN="$token" "$PYTHON" - <<'PY'
import os
from gonio_api import AuthenticatedClient
from gonio_api.api.instruments import list_instruments
from gonio_api.api.plans import dry_run_plan
from gonio_api.api.samples import create_sample, get_sample
from gonio_api.models import NewSample, PlanRequest

client = AuthenticatedClient(base_url=os.environ["GONIO_BASE"], token=os.environ["GONIO_TOKEN"])
for i in list_instruments.sync(client=client):
    print("listInstruments:", i.id, i.kind, i.state)
made = create_sample.sync(client=client, body=NewSample.from_dict({
    "name": "Grey screen 5%", "manufacturer": "Example Fabrics", "product": "SC-5",
    "thickness_mm": 0.6, "openness": 0.05, "device_type": "Woven shade"}))
print("createSample:", made.id, made.name)
got = get_sample.sync(client=client, id=made.id)
print("getSample:", got.id, got.name, got.device_type, got.thickness_mm)
dry = dry_run_plan.sync(client=client, body=PlanRequest.from_dict({
    "name": "coarse", "instrument": list_instruments.sync(client=client)[0].id,
    "plan": {"bsdf": {"incident": [{"theta_deg": 0, "phi_deg": 0}], "coverage": "sphere",
                      "step_deg": 15}}}))
print("dryRunPlan:", dry.point_count, "points,", round(dry.estimate_s, 1), "s")
missing = get_sample.sync_detailed(client=client, id=10**9)
print("getSample of none:", int(missing.status_code), missing.parsed.type_)
PY
