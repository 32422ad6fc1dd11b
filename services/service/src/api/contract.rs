//! The published contract at `/openapi.json`: utoipa's document from the handlers' annotations,
//! completed here with what every operation shares and each annotation would only repeat (the
//! path parameters, the problem responses a kind of operation can give, the request id), the
//! links a client follows from one resource to the next, and this lab's instrument ids.
//!
//! The rules below mirror the code paths every request takes: the extractors (`Caller`, `Path`,
//! `Query`, `ApiJson`), the body limit and the request timeout of `router`.

use super::ApiDoc;
use serde_json::{Value, json};
use utoipa::OpenApi;

const PROBLEM: &str = "#/components/schemas/Problem";

/// The document for a lab whose instruments have these ids.
pub fn document(instruments: &[String]) -> Value {
    let mut doc = serde_json::to_value(ApiDoc::openapi()).unwrap_or_else(|_| json!({}));
    complete(&mut doc, instruments);
    doc
}

fn complete(doc: &mut Value, instruments: &[String]) {
    doc["openapi"] = json!("3.1.0");
    doc["info"]["version"] = json!(env!("CARGO_PKG_VERSION"));
    let Some(paths) = doc["paths"].as_object_mut() else {
        return;
    };
    for (path, item) in paths.iter_mut() {
        let Some(item) = item.as_object_mut() else {
            continue;
        };
        for (method, op) in item.iter_mut() {
            if !matches!(method.as_str(), "get" | "post" | "put" | "delete" | "patch") {
                continue;
            }
            declare_path_parameters(path, op, instruments);
            declare_query_parameters(op);
            declare_specific_problems(op);
            declare_problems(path, op);
            declare_request_id(op);
        }
    }
    if let Some(ids) = non_empty(instruments) {
        // A scan names one of the lab's instruments; the ids are the lab's configuration.
        let schemas = &mut doc["components"]["schemas"];
        for name in ["ScanRequest", "PlanRequest"] {
            if let Some(p) = schemas[name]["properties"].get_mut("instrument") {
                restrict_to(p, &ids);
            }
        }
    }
    constrain(&mut doc["components"]["schemas"]);
    doc["paths"]["/v1/scenes"]["post"]["requestBody"]["content"]["application/json"]["schema"] =
        json!({"$ref": "#/components/schemas/SceneProfile"});
    link(doc);
}

/// The limits the handlers' validation enforces, stated in the schemas it validates: a body the
/// schema allows passes every field check, one it forbids fails one, naming the field. Rules
/// across fields (a plan's total points, a meter log's readings), the instrument's reach and the
/// referenced resources' states are 409s, not schema.
fn constrain(schemas: &mut Value) {
    use crate::plan::{MAX_NAME_CHARS, NAME_PATTERN};
    let name = json!({"type": "string", "maxLength": MAX_NAME_CHARS, "pattern": NAME_PATTERN});
    for (schema, field, patch) in field_limits() {
        merge(&mut schemas[schema]["properties"][field], &patch);
    }
    for (schema, field) in NAMES {
        schemas[schema]["properties"][field] = name.clone();
    }
    let detector_band = json!({"type": "string", "enum": ["Visible", "Solar"],
        "description": "the detector head: Visible (photopic, CIE 1931 Y) or Solar (radiometric)"});
    for schema in ["BsdfPlan", "CalibrationPlan"] {
        schemas[schema]["properties"]["band"] = detector_band.clone();
    }
    rest(schemas);
}

/// The fields that are names (`crate::plan::is_name`).
const NAMES: [(&str, &str); 6] = [
    ("PlanRequest", "name"),
    ("ReflectanceStandard", "name"),
    ("NewSample", "name"),
    ("NewSample", "manufacturer"),
    ("NewSample", "product"),
    ("TokenRequest", "name"),
];

/// Each field's limits, as `crate::plan` and the handlers check them.
fn field_limits() -> Vec<(&'static str, &'static str, Value)> {
    use crate::plan::{MAX_INCIDENT, MIN_REFINEMENT_STEP_DEG, MIN_STEP_DEG};
    let unit = json!({"minimum": 0.0, "maximum": 1.0});
    let chunk = json!({"minimum": 1, "maximum": 4096});
    vec![
        (
            "IncidentAngles",
            "theta_deg",
            json!({"minimum": 0.0, "maximum": 180.0}),
        ),
        (
            "IncidentAngles",
            "phi_deg",
            json!({"minimum": 0.0, "exclusiveMaximum": 360.0}),
        ),
        (
            "BsdfPlan",
            "incident",
            json!({"minItems": 1, "maxItems": MAX_INCIDENT}),
        ),
        (
            "BsdfPlan",
            "step_deg",
            json!({"minimum": MIN_STEP_DEG, "maximum": 45.0}),
        ),
        ("BsdfPlan", "chunk_points", chunk.clone()),
        (
            "Refinement",
            "step_deg",
            json!({"minimum": MIN_REFINEMENT_STEP_DEG, "maximum": 10.0}),
        ),
        (
            "Refinement",
            "radius_deg",
            json!({"exclusiveMinimum": 0.0, "maximum": 30.0}),
        ),
        ("Refinement", "min_fraction_of_max", unit.clone()),
        (
            "Refinement",
            "min_over_median",
            json!({"minimum": 1.0, "maximum": 1e9}),
        ),
        (
            "Refinement",
            "max_peaks",
            json!({"minimum": 0, "maximum": 10}),
        ),
        (
            "Adaptive",
            "target_error",
            json!({"exclusiveMinimum": 0.0, "maximum": 1.0}),
        ),
        (
            "Adaptive",
            "max_points",
            json!({"minimum": 1, "maximum": crate::plan::MAX_PLAN_POINTS}),
        ),
        ("Adaptive", "batch", json!({"minimum": 1, "maximum": 1000})),
        (
            "CalibrationPlan",
            "dark_readings",
            json!({"minimum": 1, "maximum": 1000}),
        ),
        (
            "CalibrationPlan",
            "beam_readings",
            json!({"minimum": 2, "maximum": 1000}),
        ),
        (
            "ReflectanceStandard",
            "reflectance",
            json!({"exclusiveMinimum": 0.0, "maximum": 1.0}),
        ),
        (
            "MeterLogPlan",
            "interval_ms",
            json!({"minimum": 10, "maximum": 3_600_000}),
        ),
        (
            "MeterLogPlan",
            "duration_s",
            json!({"exclusiveMinimum": 0.0}),
        ),
        ("MeterLogPlan", "chunk_points", chunk),
        (
            "NewSample",
            "thickness_mm",
            json!({"exclusiveMinimum": 0.0, "exclusiveMaximum": 1000.0}),
        ),
        ("NewSample", "openness", unit.clone()),
        (
            "NewSample",
            "conductivity_w_per_mk",
            json!({"exclusiveMinimum": 0.0, "exclusiveMaximum": 1000.0}),
        ),
        ("NewSample", "emissivity_front", unit.clone()),
        ("NewSample", "emissivity_back", unit.clone()),
        ("NewSample", "tir", unit.clone()),
        ("NewSample", "permeability_factor", unit),
        (
            "NewSample",
            "device_type",
            json!({"enum": gonio_core::window::DEVICE_TYPES}),
        ),
        (
            "ModelRequest",
            "scan_ids",
            json!({"minItems": 1, "maxItems": 100}),
        ),
        ("ModelRequest", "symmetry", {
            let mut names = json!(super::models::SYMMETRIES);
            names.as_array_mut().expect("an array").push(Value::Null);
            json!({"enum": names})
        }),
        ("TokenRequest", "scopes", json!({"minItems": 1})),
        (
            "MoveRequest",
            "position",
            json!({"minimum": 0, "maximum": u32::MAX}),
        ),
        (
            "TokenRequest",
            "expires_in_s",
            json!({"minimum": 1,
            "maximum": super::tokens::MAX_EXPIRES_IN_S}),
        ),
    ]
}

/// What is not a field's own limit: rules between fields that a schema states, and schemas
/// utoipa cannot derive.
fn rest(schemas: &mut Value) {
    // A scan runs a stored plan or one given inline: exactly one of the two, the other absent
    // or null.
    schemas["ScanRequest"]["oneOf"] = json!([
        {"required": ["plan"], "properties": {"plan": {"$ref": "#/components/schemas/PlanSpec"},
                                              "plan_id": {"type": "null"}}},
        {"required": ["plan_id"], "properties": {"plan_id": {"type": "integer", "format": "int64"},
                                                 "plan": {"type": "null"}}},
    ]);
    schemas["SceneProfile"] = scene_profile();
    // serde takes one key per externally tagged plan: {"bsdf": {...}} and nothing beside it.
    if let Some(variants) = schemas["PlanSpec"]["oneOf"].as_array_mut() {
        for v in variants {
            if v["type"] == "object" {
                v["additionalProperties"] = json!(false);
            }
        }
    }
    // A stored sample is its NewSample fields (flattened) with an id and a creation time; the
    // NewSample schema refuses unknown fields, so the record's schema lists them all itself.
    let mut sample = schemas["NewSample"].clone();
    if let Some(props) = sample["properties"].as_object_mut() {
        props.insert("id".into(), json!({"type": "integer", "format": "int64"}));
        props.insert(
            "created_ms".into(),
            json!({"type": "integer", "format": "int64"}),
        );
    }
    if let Some(required) = sample["required"].as_array_mut() {
        required.extend([json!("id"), json!("created_ms")]);
    }
    sample["description"] = json!("A sample as stored: its metadata, id and creation time.");
    schemas["Sample"] = sample;
}

/// A path as one JSON pointer segment.
fn escape(path: &str) -> String {
    path.replace('~', "~0").replace('/', "~1")
}

/// Sets each key of `patch` on `schema`.
fn merge(schema: &mut Value, patch: &Value) {
    if let (Some(s), Some(p)) = (schema.as_object_mut(), patch.as_object()) {
        for (k, v) in p {
            s.insert(k.clone(), v.clone());
        }
    }
}

/// A scene profile as JSON: the keys of gonio's scene TOML (`core::scene`), with its limits.
fn scene_profile() -> Value {
    let number = |lo: f64, hi: f64| json!({"type": "number", "minimum": lo, "maximum": hi});
    json!({
        "type": "object",
        "description": "the incident directions a scene needs: the sun over a year at a site \
                        (site, facade, hours), or a list of directions",
        "additionalProperties": false,
        "required": ["name"],
        "properties": {
            "name": {"type": "string", "maxLength": crate::plan::MAX_NAME_CHARS,
                     "pattern": crate::plan::NAME_PATTERN},
            "components": {"type": "array", "minItems": 1,
                           "items": {"type": "string", "enum": ["tf", "tb", "rf", "rb"]}},
            "bands": {"type": "array", "minItems": 1, "items": {"type": "string"}},
            "margin_deg": number(0.0, 90.0),
            "site": {"type": "object", "additionalProperties": false,
                     "required": ["latitude_deg", "longitude_deg", "utc_offset_h"],
                     "properties": {"latitude_deg": number(-90.0, 90.0),
                                    "longitude_deg": number(-180.0, 180.0),
                                    "utc_offset_h": number(-14.0, 14.0)}},
            "facade": {"type": "object", "additionalProperties": false,
                       "required": ["azimuth_deg", "tilt_deg"],
                       "properties": {"azimuth_deg": number(0.0, 360.0),
                                      "tilt_deg": number(0.0, 180.0)}},
            "hours": {"type": "object", "additionalProperties": false,
                      "required": ["first_hour", "last_hour"],
                      "properties": {
                          "first_hour": number(0.0, 24.0),
                          "last_hour": number(0.0, 24.0),
                          "step_minutes": number(1.0, 1440.0),
                          "year": {"type": "integer", "minimum": 1800, "maximum": 2100},
                          "days": {"oneOf": [
                              {"type": "string", "pattern": "^[Aa][Ll][Ll]$"},
                              {"type": "array", "minItems": 1, "items": {"type": "string",
                               "pattern": "^([Mm][Oo][Nn]|[Tt][Uu][Ee]|[Ww][Ee][Dd]|[Tt][Hh][Uu]|[Ff][Rr][Ii]|[Ss][Aa][Tt]|[Ss][Uu][Nn])"}},
                          ]},
                      }},
            "direction": {"type": "array", "minItems": 1, "items": {
                "type": "object", "additionalProperties": false,
                "required": ["theta_deg", "phi_deg"],
                "properties": {"theta_deg": {"type": "number", "minimum": 0.0, "maximum": 180.0,
                                             "not": {"const": 90}},
                               "phi_deg": {"type": "number"}}}},
        },
        // `{"not": {}}`: the key must be absent (the boolean schema `false`, in the form
        // client generators read).
        "oneOf": [
            {"required": ["direction"],
             "properties": {"site": {"not": {}}, "facade": {"not": {}}, "hours": {"not": {}}}},
            {"required": ["site", "facade", "hours"], "properties": {"direction": {"not": {}}}},
        ],
    })
}

fn non_empty(instruments: &[String]) -> Option<Value> {
    (!instruments.is_empty()).then(|| json!(instruments))
}

/// Adds `enum` to a string schema, or to the string branch of a nullable one.
fn restrict_to(schema: &mut Value, ids: &Value) {
    match schema["type"].clone() {
        Value::String(t) if t == "string" => schema["enum"] = ids.clone(),
        Value::Array(_) => {
            // ["string", "null"]: an id or null.
            let mut with_null = ids.as_array().cloned().unwrap_or_default();
            with_null.push(Value::Null);
            schema["enum"] = Value::Array(with_null);
        }
        _ => {}
    }
}

/// Every `{name}` of the path template as a required parameter, typed as the handler's
/// extractor parses it; a declaration the annotation made is kept.
fn declare_path_parameters(path: &str, op: &mut Value, instruments: &[String]) {
    let names: Vec<&str> = path
        .split('/')
        .filter_map(|s| s.strip_prefix('{').and_then(|s| s.strip_suffix('}')))
        .collect();
    if let Some(params) = op.get_mut("parameters").and_then(Value::as_array_mut) {
        params.retain(|p| p["in"] != "path" || names.iter().any(|n| p["name"] == *n));
    }
    if names.is_empty() {
        return;
    }
    if !op["parameters"].is_array() {
        op["parameters"] = json!([]);
    }
    let params = op["parameters"].as_array_mut().expect("an array");
    for name in names {
        let schema = match (name, path.starts_with("/v1/instruments/")) {
            ("id", true) => match non_empty(instruments) {
                Some(ids) => json!({"type": "string", "enum": ids}),
                None => json!({"type": "string", "minLength": 1}),
            },
            ("id", false) => json!({"type": "integer", "format": "int64"}),
            ("sha256", _) => json!({"type": "string", "pattern": "^[0-9a-f]{64}$"}),
            _ => json!({"type": "string", "minLength": 1}),
        };
        let description = match name {
            "sha256" => "the artifact's SHA-256, lower-case hex",
            "name" => "a file name as the listing gives it",
            _ => "the resource's id",
        };
        match params
            .iter_mut()
            .find(|p| p["in"] == "path" && p["name"] == name)
        {
            Some(p) => {
                p["schema"] = schema;
                p["required"] = json!(true);
            }
            None => params.push(json!({
                "name": name, "in": "path", "required": true,
                "description": description, "schema": schema,
            })),
        }
    }
}

/// The query parameters and headers as the handlers parse them, by operation.
fn declare_query_parameters(op: &mut Value) {
    use super::models::JOB_STATES;
    let page = [
        (
            "page_size",
            json!({"type": "integer", "minimum": 1, "maximum": 500}),
        ),
        (
            "page_token",
            json!({"type": "string", "pattern": super::PAGE_TOKEN_PATTERN}),
        ),
    ];
    let scan_states: Vec<&str> = gonio_store::ScanState::ALL
        .iter()
        .map(|s| s.as_str())
        .collect();
    let params: Vec<(&str, Value)> = match op["operationId"].as_str().unwrap_or("") {
        "listScans" => {
            let mut v = vec![("state", json!({"type": "string", "enum": scan_states}))];
            v.extend(page.clone());
            v
        }
        "getHistory" => page.to_vec(),
        "listJobs" => vec![("state", json!({"type": "string", "enum": JOB_STATES}))],
        "streamScanEvents" => vec![
            ("after", json!({"type": "integer", "format": "int64"})),
            ("access_token", json!({"type": "string"})),
        ],
        "getModelBsdf" => vec![
            (
                "basis",
                json!({"type": "string",
                "enum": ["klems-full", "klems-half", "klems-quarter", "ttree"]}),
            ),
            ("k", json!({"type": "integer", "minimum": 2, "maximum": 8})),
            (
                "cull",
                json!({"type": "number", "minimum": 0.0, "exclusiveMaximum": 100.0}),
            ),
            (
                "scene",
                json!({"type": "integer", "format": "int64", "minimum": 1}),
            ),
            (
                "profile",
                json!({"type": "string", "enum": ["radiance", "window"]}),
            ),
        ],
        _ => vec![],
    };
    let idempotent = matches!(
        op["operationId"].as_str(),
        Some("createScan" | "createPlan" | "createSample" | "createScene")
    );
    let Some(list) = op
        .as_object_mut()
        .map(|o| o.entry("parameters").or_insert_with(|| json!([])))
        .and_then(Value::as_array_mut)
    else {
        return;
    };
    for (name, schema) in params {
        match list
            .iter_mut()
            .find(|p| p["in"] == "query" && p["name"] == name)
        {
            Some(p) => p["schema"] = schema,
            None => {
                list.push(json!({"name": name, "in": "query", "required": false, "schema": schema}))
            }
        }
    }
    if idempotent {
        list.retain(|p| !(p["in"] == "header" && p["name"] == "Idempotency-Key"));
        list.push(json!({
            "name": "Idempotency-Key", "in": "header", "required": false,
            "description": "a retried create with the same key gets the first answer; the same key with another body is refused (409)",
            "schema": {"type": "string", "pattern": super::IDEMPOTENCY_KEY_PATTERN},
        }));
    }
}

/// The refusals particular to an operation, beyond those of its shape.
fn declare_specific_problems(op: &mut Value) {
    let specific: &[(&str, &str)] = match op["operationId"].as_str().unwrap_or("") {
        "createScan" => &[
            (
                "404",
                "the plan, sample or calibration scan the body names does not exist; `errors[]` names the field",
            ),
            (
                "409",
                "the plan cannot run as asked: on this instrument (kind, band, reach), within the service's limits (points), with this calibration; or the Idempotency-Key came with another body",
            ),
        ],
        "createPlan" | "dryRunPlan" => &[
            ("404", "the instrument the body names does not exist"),
            (
                "409",
                "the plan is valid field by field but cannot run: too many points in all, an incident direction the sample axes cannot set, a kind or band the instrument does not have; or the Idempotency-Key came with another body",
            ),
        ],
        "createModel" => &[
            ("404", "a scan the body names does not exist"),
            (
                "409",
                "a scan is not a completed BSDF scan, or the scans are of different samples",
            ),
        ],
        "moveInQueue" => &[("404", "the scan does not exist")],
        "createScene" => &[
            ("413", "the profile is larger than 256 KiB"),
            (
                "409",
                "the profile is valid key by key but gives no directions (first_hour after last_hour, a facade the sun never faces in the hours of use); or the Idempotency-Key came with another body",
            ),
        ],
        "createSample" => &[("409", "the Idempotency-Key came with another body")],
        "getModelBsdf" => &[
            (
                "404",
                "no model with this id, or no scene with the id `scene` gives",
            ),
            (
                "409",
                "the parameters contradict each other (k with a Klems basis, scene or a half basis with profile=window), the model is not fitted, its sample lacks what a WINDOW file needs, or the file's job failed",
            ),
        ],
        "getScanCsv" => &[("409", "the scan is not a meter log")],
        "revokeToken" => &[("409", "the token is the one the request is made with")],
        "certifyFile" => &[
            (
                "409",
                "the file is already certified, or its QA gate refuses it (each failed check in `detail`)",
            ),
            (
                "503",
                "the lab has no signing key (gonio key create, then certificate_key in gonio.toml)",
            ),
        ],
        _ => &[],
    };
    let Some(responses) = op["responses"].as_object_mut() else {
        return;
    };
    for (status, description) in specific {
        responses.insert(status.to_string(), problem(description));
    }
}

fn problem(description: &str) -> Value {
    json!({
        "description": description,
        "content": {"application/problem+json": {"schema": {"$ref": PROBLEM}}},
    })
}

/// The refusals an operation can give by its shape, each an `application/problem+json`
/// Problem; the statuses an annotation declared keep their words but get the problem's
/// media type.
fn declare_problems(path: &str, op: &mut Value) {
    let secured = op["security"].as_array().is_some_and(|s| {
        s.iter()
            .any(|r| r.as_object().is_some_and(|o| !o.is_empty()))
    });
    let params = op["parameters"].as_array().cloned().unwrap_or_default();
    let has_path = params.iter().any(|p| p["in"] == "path");
    let has_query_or_header = params
        .iter()
        .any(|p| p["in"] == "query" || p["in"] == "header");
    let json_body = op["requestBody"]["content"]
        .get("application/json")
        .is_some();
    let any_body = op.get("requestBody").is_some();
    let streams = path.ends_with("/events");
    let mut shared: Vec<(&str, &str)> = vec![];
    if has_path || has_query_or_header || json_body {
        shared.push((
            "400",
            "a parameter that does not parse, or a body that is not JSON; `errors[]` names it",
        ));
    }
    if secured {
        shared.push((
            "401",
            "no bearer token, or one that is unknown, revoked or expired",
        ));
        shared.push(("403", "the token lacks the scope this operation needs"));
    }
    if has_path {
        shared.push(("404", "no resource with this id"));
    }
    if !streams {
        shared.push((
            "408",
            "the request was not read and answered in time (a body sent too slowly?)",
        ));
    }
    if any_body {
        shared.push(("413", "the body is larger than 4 MiB"));
        shared.push((
            "415",
            "the body's Content-Type is not one this operation reads",
        ));
    }
    if json_body {
        shared.push((
            "422",
            "the body breaks the schema: a wrong type, a missing or unknown field, a value out of range; `errors[]` names each field by JSON pointer",
        ));
    }
    shared.push(("500", "the service failed; the error is in its log"));
    let responses = op["responses"].as_object_mut();
    let Some(responses) = responses else { return };
    for (status, description) in shared {
        responses
            .entry(status.to_string())
            .or_insert_with(|| problem(description));
    }
    for (_, r) in responses.iter_mut() {
        let Some(content) = r.get_mut("content").and_then(Value::as_object_mut) else {
            continue;
        };
        if content
            .get("application/json")
            .is_some_and(|m| m["schema"]["$ref"] == PROBLEM)
            && let Some(schema) = content.remove("application/json")
        {
            content.insert("application/problem+json".into(), schema);
        }
    }
}

/// Every answer carries the request's id.
fn declare_request_id(op: &mut Value) {
    let Some(responses) = op["responses"].as_object_mut() else {
        return;
    };
    for (_, r) in responses.iter_mut() {
        r["headers"]["X-Request-Id"] = json!({
            "description": "the client's own X-Request-Id, else one the service made; in its log",
            "schema": {"type": "string"},
        });
    }
}

/// Links from each create to what a client does next with what it made: a sample, a plan, a
/// scan, a model, a file, a token, a scene.
fn link(doc: &mut Value) {
    let links: &[(&str, &str, &str, Value)] = &[
        (
            "/v1/samples",
            "post",
            "201",
            json!({
                "GetSample": {"operationId": "getSample", "parameters": {"id": "$response.body#/id"}},
                "ScanSample": {"operationId": "createScan", "requestBody": {"sample_id": "$response.body#/id"}},
            }),
        ),
        (
            "/v1/plans",
            "post",
            "201",
            json!({
                "GetPlan": {"operationId": "getPlan", "parameters": {"id": "$response.body#/id"}},
            }),
        ),
        (
            "/v1/scans",
            "post",
            "202",
            json!({
                "GetScan": {"operationId": "getScan", "parameters": {"id": "$response.body#/scan/id"}},
                "PauseScan": {"operationId": "pauseScan", "parameters": {"id": "$response.body#/scan/id"}},
                "ResumeScan": {"operationId": "resumeScan", "parameters": {"id": "$response.body#/scan/id"}},
                "StopScan": {"operationId": "stopScan", "parameters": {"id": "$response.body#/scan/id"}},
                "AbortScan": {"operationId": "abortScan", "parameters": {"id": "$response.body#/scan/id"}},
                "ScanRuns": {"operationId": "listScanRuns", "parameters": {"id": "$response.body#/scan/id"}},
                "ScanData": {"operationId": "getScanData", "parameters": {"id": "$response.body#/scan/id"}},
                "FitScan": {"operationId": "createModel", "requestBody": {"scan_ids": ["$response.body#/scan/id"]}},
            }),
        ),
        (
            "/v1/models",
            "post",
            "202",
            json!({
                "GetModel": {"operationId": "getModel", "parameters": {"id": "$response.body#/model/id"}},
                "GetFitJob": {"operationId": "getJob", "parameters": {"id": "$response.body#/job/id"}},
                "RequestFile": {"operationId": "getModelBsdf", "parameters": {"id": "$response.body#/model/id"}},
            }),
        ),
        (
            "/v1/models/{id}/bsdf",
            "get",
            "202",
            json!({
                "GetGenerateJob": {"operationId": "getJob", "parameters": {"id": "$response.body#/job/id"}},
            }),
        ),
        (
            "/v1/models/{id}/bsdf",
            "get",
            "200",
            json!({
                "GetFile": {"operationId": "getFile", "parameters": {"id": "$response.header.Gonio-File-Id"}},
                "CertifyFile": {"operationId": "certifyFile", "parameters": {"id": "$response.header.Gonio-File-Id"}},
            }),
        ),
        (
            "/v1/tokens",
            "post",
            "201",
            json!({
                "RevokeToken": {"operationId": "revokeToken", "parameters": {"id": "$response.body#/id"}},
            }),
        ),
        (
            "/v1/scenes",
            "post",
            "201",
            json!({
                "GetScene": {"operationId": "getScene", "parameters": {"id": "$response.body#/id"}},
            }),
        ),
    ];
    for (path, method, status, l) in links {
        let r = doc
            .pointer_mut(&format!(
                "/paths/{}/{method}/responses/{status}",
                escape(path)
            ))
            .and_then(Value::as_object_mut);
        if let Some(r) = r {
            r.insert("links".into(), l.clone());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A limit set on a field utoipa does not generate (a rename, a typo) would make a field
    /// of its own and leave the real one unlimited.
    #[test]
    fn every_limited_field_is_one_the_schemas_have() {
        let doc = serde_json::to_value(ApiDoc::openapi()).unwrap();
        let schemas = &doc["components"]["schemas"];
        let fields = field_limits();
        let names = NAMES.iter().map(|(s, f)| (*s, *f));
        for (schema, field) in fields.iter().map(|(s, f, _)| (*s, *f)).chain(names) {
            assert!(
                schemas[schema]["properties"].get(field).is_some(),
                "{schema}.{field} is not in the generated schemas"
            );
        }
    }

    #[test]
    fn every_operation_has_an_id_a_scope_and_its_path_parameters() {
        let doc = document(&["gonio-1".into()]);
        for (path, item) in doc["paths"].as_object().unwrap() {
            for (method, op) in item.as_object().unwrap() {
                assert!(op["operationId"].is_string(), "{method} {path}");
                assert!(
                    op["security"][0]["bearer"][0].is_string(),
                    "{method} {path}"
                );
                for name in path.split('/').filter_map(|s| s.strip_prefix('{')) {
                    let name = name.trim_end_matches('}');
                    let declared = op["parameters"].as_array().is_some_and(|ps| {
                        ps.iter().any(|p| p["in"] == "path" && p["name"] == name)
                    });
                    assert!(declared, "{method} {path}: {name}");
                }
                assert!(op["responses"]["401"].is_object(), "{method} {path}");
            }
        }
    }
}
