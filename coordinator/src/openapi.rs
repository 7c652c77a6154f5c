//! `/v1/openapi.json`: the OpenAPI 3.1 description of every path the coordinator serves, written
//! out by hand beside `api.rs` (a test checks that every routed path is described).

use serde_json::{json, Value};

fn op(
    summary: &str,
    role: Option<&str>,
    request: Option<&str>,
    responses: &[(&str, &str)],
) -> Value {
    let mut o = json!({ "summary": summary, "responses": {} });
    for (code, what) in responses {
        o["responses"][*code] = json!({ "description": what });
    }
    if let Some(role) = role {
        o["security"] = json!([{ "bearer": [] }]);
        o["x-role"] = json!(role);
        o["responses"]["401"] = json!({ "description": "no bearer token sent" });
        o["responses"]["403"] = json!({ "description": "the token is not this role's" });
    }
    if let Some(media) = request {
        o["requestBody"] = json!({ "required": true, "content": { media: {} } });
    }
    o
}

fn id_param(name: &str) -> Value {
    json!({ "name": name, "in": "path", "required": true, "schema": { "type": "integer" } })
}

pub fn document() -> Value {
    let s = Some("submit");
    let w = Some("worker");
    let mut paths = serde_json::Map::new();
    let mut add = |path: &str, method: &str, mut o: Value, params: &[&str]| {
        if !params.is_empty() {
            o["parameters"] = Value::Array(params.iter().map(|p| id_param(p)).collect());
        }
        paths.entry(path.to_owned()).or_insert_with(|| json!({}))[method] = o;
    };
    add(
        "/healthz",
        "get",
        op("liveness", None, None, &[("200", "ok")]),
        &[],
    );
    add(
        "/metrics",
        "get",
        op(
            "Prometheus metrics: queue depth, lease expiries, job durations",
            None,
            None,
            &[("200", "text exposition 0.0.4")],
        ),
        &[],
    );
    add(
        "/v1/openapi.json",
        "get",
        op("this document", None, None, &[("200", "OpenAPI 3.1")]),
        &[],
    );
    add(
        "/v1/campaigns",
        "post",
        op(
            "submit a campaign (application/yaml or application/json)",
            s,
            Some("application/yaml"),
            &[
                ("201", "created: CampaignCreated {id, name, resumed, jobs}"),
                (
                    "200",
                    "the identical spec exists: resumed, its finished jobs kept",
                ),
                ("400", "malformed YAML/JSON: {error, line, column}"),
                ("413", "body over the size limit"),
                ("415", "unsupported content type"),
                (
                    "422",
                    "unknown field or value out of range: {error} names the field path and range",
                ),
            ],
        ),
        &[],
    );
    add(
        "/v1/campaigns",
        "get",
        op(
            "list campaigns with their states",
            s,
            None,
            &[("200", "[CampaignStatus]")],
        ),
        &[],
    );
    add(
        "/v1/campaigns/{id}",
        "get",
        op(
            "state (queued|running|done|failed|cancelled), job counts, ETA, failures",
            s,
            None,
            &[("200", "CampaignStatus"), ("404", "unknown campaign")],
        ),
        &["id"],
    );
    add(
        "/v1/campaigns/{id}",
        "delete",
        op(
            "cancel: unfinished jobs are cancelled, their leases stop being current",
            s,
            None,
            &[("200", "CampaignStatus"), ("404", "unknown campaign")],
        ),
        &["id"],
    );
    add(
        "/v1/campaigns/{id}/retry",
        "post",
        op(
            "re-queue only the failed jobs",
            s,
            None,
            &[("200", "{requeued}"), ("404", "unknown campaign")],
        ),
        &["id"],
    );
    add(
        "/v1/campaigns/{id}/spec",
        "get",
        op(
            "the spec as posted (submit or worker role)",
            w,
            None,
            &[("200", "YAML or JSON text"), ("404", "unknown campaign")],
        ),
        &["id"],
    );
    add(
        "/v1/campaigns/{id}/summary",
        "get",
        op(
            "summary.json: per frequency and mode min, quartiles, median, max, mean",
            s,
            None,
            &[("200", "summary.json"), ("404", "unknown campaign")],
        ),
        &["id"],
    );
    add(
        "/v1/campaigns/{id}/variations/{n}",
        "get",
        op(
            "one variation with its per-region table",
            s,
            None,
            &[
                ("200", "variation"),
                ("404", "unknown campaign or variation"),
            ],
        ),
        &["id", "n"],
    );
    add(
        "/v1/campaigns/{id}/results.csv",
        "get",
        op(
            "every result row as CSV",
            s,
            None,
            &[("200", "text/csv"), ("404", "unknown campaign")],
        ),
        &["id"],
    );
    add(
        "/v1/campaigns/{id}/figures/{name}",
        "get",
        op(
            "a figure as SVG",
            s,
            None,
            &[
                ("200", "image/svg+xml"),
                ("404", "unknown campaign or figure"),
            ],
        ),
        &["id", "name"],
    );
    add(
        "/v1/campaigns/{id}/files",
        "get",
        op(
            "names of every output file (as `phevlab run --out` writes them)",
            s,
            None,
            &[("200", "[name]"), ("404", "unknown campaign")],
        ),
        &["id"],
    );
    add(
        "/v1/campaigns/{id}/files/{path}",
        "get",
        op(
            "one output file",
            s,
            None,
            &[("200", "the file"), ("404", "unknown campaign or file")],
        ),
        &["id", "path"],
    );
    add(
        "/v1/jobs/claim",
        "post",
        op(
            "long-poll for a job: ClaimRequest {worker, wait_ms ≤ 30000}",
            w,
            Some("application/json"),
            &[
                ("200", "LeasedJob with a fresh lease_token"),
                ("204", "no job before wait_ms ran out"),
            ],
        ),
        &[],
    );
    add(
        "/v1/jobs/{id}/heartbeat",
        "post",
        op(
            "extend the lease: HeartbeatRequest {lease_token}",
            w,
            Some("application/json"),
            &[
                ("200", "{outcome: accepted}"),
                ("409", "the token is not current"),
                ("404", "unknown job"),
            ],
        ),
        &["id"],
    );
    add(
        "/v1/jobs/{id}/complete",
        "post",
        op(
            "store the result: CompleteRequest {lease_token, result, duration_s}",
            w,
            Some("application/json"),
            &[
                ("200", "{outcome: accepted|duplicate}"),
                (
                    "409",
                    "the token is not current (late completion of an expired lease)",
                ),
                ("404", "unknown job"),
            ],
        ),
        &["id"],
    );
    add("/v1/jobs/{id}/fail", "post", op("report a failure: FailRequest {lease_token, error, disposition: retry|permanent|release}", w, Some("application/json"), &[("200", "{outcome}"), ("409", "the token is not current"), ("404", "unknown job")]), &["id"]);
    json!({
        "openapi": "3.1.0",
        "info": { "title": "phevlab coordinator", "version": env!("CARGO_PKG_VERSION") },
        "components": { "securitySchemes": { "bearer": { "type": "http", "scheme": "bearer" } } },
        "paths": Value::Object(paths),
    })
}
