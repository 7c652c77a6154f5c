//! `/v1/openapi.json`: the OpenAPI 3.1 description of every path the coordinator serves (the
//! API, and the dashboard's pages and assets), written out by hand beside `api.rs` (a test
//! checks that every routed path is described). `x-role` names the role an operation needs:
//! `read` is the read token or the submit token.

use serde_json::{json, Value};

fn problem(description: &str) -> Value {
    json!({
        "description": description,
        "content": { "application/problem+json": { "schema": { "$ref": "#/components/schemas/Problem" } } }
    })
}

fn op(
    summary: &str,
    role: Option<&str>,
    request: Option<&str>,
    responses: &[(&str, &str)],
) -> Value {
    let mut o = json!({ "summary": summary, "responses": {} });
    for (code, what) in responses {
        o["responses"][*code] = if code.starts_with('4') || code.starts_with('5') {
            problem(what)
        } else {
            json!({ "description": what })
        };
    }
    if let Some(role) = role {
        o["security"] = json!([{ "bearer": [] }]);
        o["x-role"] = json!(role);
        o["responses"]["401"] = problem("no bearer token sent (checked before anything else)");
        o["responses"]["403"] = problem("the token is not this role's");
    }
    if let Some(schema) = request {
        o["requestBody"] = json!({ "required": true, "content": { "application/json": {
            "schema": { "$ref": format!("#/components/schemas/{schema}") }
        } } });
        o["responses"]["400"] = problem("the body does not parse: {detail, line, column}");
        o["responses"]["413"] = problem("body over the size limit");
        o["responses"]["422"] =
            problem("a value out of range or of the wrong type: {detail, field}");
    }
    if o["responses"].get("403").is_none() {
        o["responses"]["403"] = problem(
            "open mode (a role without a token): a Host that is not a loopback name, another \
             site's Origin, or a POST of a media type a form can send; `field` names the header",
        );
    }
    o["responses"]["408"] = problem("the request body stopped arriving (too slow, or a pause)");
    o["responses"]["500"] = problem("a fault of the server (logged)");
    o["responses"]["503"] = problem(
        "the coordinator is at its limit of requests in flight (or of plannings): retry after \
         the Retry-After seconds",
    );
    o
}

fn path_param(name: &str) -> Value {
    let schema = match name {
        "id" => json!({ "type": "integer", "format": "int64" }),
        "n" => json!({ "type": "integer", "format": "int64", "minimum": 0, "maximum": i64::MAX }),
        _ => json!({ "type": "string" }),
    };
    json!({ "name": name, "in": "path", "required": true, "schema": schema })
}

/// A query parameter.
fn query_param(name: &str, description: &str, schema: Value) -> Value {
    json!({ "name": name, "in": "query", "required": false, "description": description, "schema": schema })
}

pub fn document() -> Value {
    let s = Some("submit");
    let w = Some("worker");
    let r = Some("read");
    let mut paths = serde_json::Map::new();
    let mut add = |path: &str, method: &str, mut o: Value, params: &[&str]| {
        if !params.is_empty() {
            o["parameters"] = Value::Array(params.iter().map(|p| path_param(p)).collect());
            o["responses"]["400"] = problem("a path parameter that is not a whole number");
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
            &[
                ("200", "text exposition 0.0.4"),
                ("401", "a metrics token is configured and none was sent"),
                ("403", "the token sent is not the metrics token"),
            ],
        ),
        &[],
    );
    add(
        "/v1/openapi.json",
        "get",
        op("this document", None, None, &[("200", "OpenAPI 3.1")]),
        &[],
    );
    let mut submit = op(
        "submit a campaign: a bundle (the spec and every file it names, as `phevlab submit` \
         sends it), or a bare YAML/JSON spec that names only built-in inputs",
        s,
        None,
        &[
            ("201", "created: CampaignCreated {id, name, resumed, jobs}"),
            (
                "200",
                "the identical submission exists: resumed, its finished jobs kept",
            ),
            ("400", "malformed YAML/JSON, or a bad query string: {detail, line, column}"),
            ("409", "the identical submission is being stored right now"),
            ("413", "body over the size limit"),
            ("415", "unsupported content type"),
            (
                "503",
                "every planning slot is busy and none freed within 20 s: retry later",
            ),
            (
                "422",
                "unknown field, a value out of range, a file not sent, over a limit: {detail, field}",
            ),
        ],
    );
    submit["parameters"] = json!([{
        "name": "source", "in": "query", "required": false,
        "description": "the name a bare spec is known by in messages (a bundle carries its own)",
        "schema": { "type": "string", "minLength": 1, "maxLength": 1024 }
    }]);
    submit["requestBody"] = json!({ "required": true, "content": {
        phevlab_protocol::queue::BUNDLE_MEDIA_TYPE: { "schema": { "$ref": "#/components/schemas/CampaignBundle" } },
        "application/yaml": { "schema": { "type": "string" } },
        "application/json": { "schema": { "type": "object" } }
    }});
    add("/v1/campaigns", "post", submit, &[]);
    let mut list = op(
        "one page of the campaigns with their states, oldest first (each with at most 3 \
         failures, their errors clipped to 300 characters); X-Total-Count says how many there \
         are in all",
        r,
        None,
        &[
            ("200", "[CampaignStatus]"),
            ("400", "a query parameter that is not a whole number"),
            ("422", "an offset or limit out of range: {detail, field}"),
        ],
    );
    list["parameters"] = json!([
        query_param(
            "offset",
            "campaigns to skip",
            json!({ "type": "integer", "minimum": 0, "maximum": i64::MAX })
        ),
        query_param(
            "limit",
            "campaigns to list (default 100)",
            json!({ "type": "integer", "minimum": 1, "maximum": 1000 })
        ),
    ]);
    add("/v1/campaigns", "get", list, &[]);
    add(
        "/v1/campaigns/{id}",
        "get",
        op(
            "state (queued|running|done|failed|cancelled), job counts, work done, ETA, \
             submitted and finished times, failures",
            r,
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
            &[
                ("200", "{requeued}"),
                ("404", "unknown campaign"),
                ("409", "the campaign is cancelled"),
            ],
        ),
        &["id"],
    );
    add(
        "/v1/campaigns/{id}/spec",
        "get",
        op(
            "the submission as posted, JSON CampaignBundle {spec, format, source, files} \
             (worker role, or a reading token: read or submit)",
            w,
            None,
            &[("200", "CampaignBundle"), ("404", "unknown campaign")],
        ),
        &["id"],
    );
    add(
        "/v1/campaigns/{id}/summary",
        "get",
        op(
            "summary.json: per frequency and mode min, quartiles, median, max, mean",
            r,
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
            r,
            None,
            &[
                ("200", "variation"),
                ("404", "unknown campaign or variation"),
            ],
        ),
        &["id", "n"],
    );
    add(
        "/v1/campaigns/{id}/summary-so-far",
        "get",
        op(
            "the summary's cells whose weeks are all solved (each equal to its cell in \
             summary.json once done), and the cells still waiting: {complete, cells, pending}",
            r,
            None,
            &[("200", "SummarySoFar"), ("404", "unknown campaign")],
        ),
        &["id"],
    );
    let mut jobs = op(
        "one page of the campaign's jobs in plan order, of one state or all: worker holding \
         the lease, claim and last heartbeat times, attempts, error",
        r,
        None,
        &[
            ("200", "JobsPage {total, offset, jobs}"),
            ("404", "unknown campaign"),
            (
                "422",
                "a state, offset or limit out of range: {detail, field}",
            ),
        ],
    );
    jobs["parameters"] = json!([
        path_param("id"),
        query_param(
            "state",
            "only jobs in this state",
            json!({ "enum": ["queued", "running", "done", "failed", "cancelled"] })
        ),
        query_param(
            "offset",
            "jobs to skip",
            json!({ "type": "integer", "minimum": 0, "maximum": i64::MAX })
        ),
        query_param(
            "limit",
            "jobs to list (default 100)",
            json!({ "type": "integer", "minimum": 1, "maximum": 1000 })
        ),
    ]);
    jobs["responses"]["400"] = problem("a path or query parameter that is not a whole number");
    add("/v1/campaigns/{id}/jobs", "get", jobs, &[]);
    let mut changes = op(
        "the change counter (bumped by every submission, claim, completion, failure, cancel, \
         retry and lease expiry): at once without `after`, else once it passes `after` or \
         `wait_ms` runs out (a long poll; the dashboard refreshes when it moves)",
        r,
        None,
        &[
            ("200", "Changes {version}"),
            ("400", "a query parameter that is not a whole number"),
            (
                "422",
                "after over 2^63 - 1 or wait_ms over 30000: {detail, field}",
            ),
        ],
    );
    changes["parameters"] = json!([
        query_param(
            "after",
            "wait until the counter is above this",
            json!({ "type": "integer", "minimum": 0, "maximum": i64::MAX })
        ),
        query_param(
            "wait_ms",
            "longest wait, ms (default 0)",
            json!({ "type": "integer", "minimum": 0, "maximum": 30000 })
        ),
    ]);
    add("/v1/changes", "get", changes, &[]);
    add(
        "/v1/role",
        "get",
        op(
            "what the token sent may do: {role: submit|read}",
            r,
            None,
            &[("200", "RoleAnswer")],
        ),
        &[],
    );
    add(
        "/",
        "get",
        op(
            "redirects to the dashboard",
            None,
            None,
            &[
                ("303", "to /ui/"),
                ("200", "the dashboard, where redirects are followed"),
            ],
        ),
        &[],
    );
    add(
        "/ui",
        "get",
        op(
            "redirects to the dashboard",
            None,
            None,
            &[
                ("303", "to /ui/"),
                ("200", "the dashboard, where redirects are followed"),
            ],
        ),
        &[],
    );
    for (path, params) in [
        ("/ui/", &[][..]),
        ("/ui/submit", &[][..]),
        ("/ui/campaigns/{id}", &["id"][..]),
        ("/ui/campaigns/{id}/sample", &["id"][..]),
        ("/ui/campaigns/{id}/variations/{n}", &["id", "n"][..]),
    ] {
        add(
            path,
            "get",
            op(
                "a dashboard page: the page shell (text/html, no data; the page's script asks \
                 the API with the user's token)",
                None,
                None,
                &[("200", "text/html")],
            ),
            params,
        );
    }
    add(
        "/ui/assets/{name}",
        "get",
        op(
            "a dashboard asset compiled into the binary (script, stylesheet, icon)",
            None,
            None,
            &[("200", "the asset"), ("404", "no such asset")],
        ),
        &["name"],
    );
    add(
        "/v1/campaigns/{id}/results.csv",
        "get",
        op(
            "every result row as CSV",
            r,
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
            r,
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
            r,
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
            r,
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
            Some("ClaimRequest"),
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
            "extend the lease: HeartbeatRequest {lease_token, rss_bytes?, memory_limit_bytes?}",
            w,
            Some("HeartbeatRequest"),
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
            Some("CompleteRequest"),
            &[
                ("200", "{outcome: accepted|duplicate}"),
                (
                    "400",
                    "the result is not what this job's kind returns for this job",
                ),
                (
                    "409",
                    "the token is not current (late completion of an expired lease)",
                ),
                ("404", "unknown job"),
            ],
        ),
        &["id"],
    );
    add("/v1/jobs/{id}/fail", "post", op("report a failure: FailRequest {lease_token, error (stored truncated to 8 KiB), disposition: retry|retry_elsewhere|permanent|release}", w, Some("FailRequest"), &[("200", "{outcome}"), ("409", "the token is not current"), ("404", "unknown job")]), &["id"]);
    json!({
        "openapi": "3.1.0",
        "info": { "title": "phevlab coordinator", "version": env!("CARGO_PKG_VERSION") },
        "components": {
            "securitySchemes": { "bearer": { "type": "http", "scheme": "bearer" } },
            "schemas": {
                "Problem": {
                    "type": "object",
                    "description": "RFC 9457 problem details, with where the fault points",
                    "required": ["type", "title", "status", "detail"],
                    "properties": {
                        "type": { "type": "string" },
                        "title": { "type": "string" },
                        "status": { "type": "integer" },
                        "detail": { "type": "string" },
                        "error": { "type": "string", "description": "= detail (older clients)" },
                        "field": { "type": "string", "description": "path of the value at fault" },
                        "line": { "type": "integer" },
                        "column": { "type": "integer" }
                    }
                },
                "ClaimRequest": {
                    "type": "object", "additionalProperties": false, "required": ["worker"],
                    "properties": {
                        "worker": { "type": "string" },
                        "wait_ms": { "type": "integer", "minimum": 0, "maximum": 30000 }
                    }
                },
                "HeartbeatRequest": {
                    "type": "object", "additionalProperties": false, "required": ["lease_token"],
                    "properties": {
                        "lease_token": { "type": "string" },
                        "rss_bytes": { "type": "integer", "minimum": 0, "description": "the worker's resident memory" },
                        "memory_limit_bytes": { "type": "integer", "minimum": 0, "description": "the memory the worker allows a job" }
                    }
                },
                "CompleteRequest": {
                    "type": "object", "additionalProperties": false,
                    "required": ["lease_token", "result", "duration_s"],
                    "properties": {
                        "lease_token": { "type": "string" },
                        "result": { "description": "what the job's kind returns (checked: 400 otherwise)" },
                        "duration_s": { "type": "number", "minimum": 0 }
                    }
                },
                "FailRequest": {
                    "type": "object", "additionalProperties": false,
                    "required": ["lease_token", "error", "disposition"],
                    "properties": {
                        "lease_token": { "type": "string" },
                        "error": { "type": "string" },
                        "disposition": { "enum": ["retry", "retry_elsewhere", "permanent", "release"] }
                    }
                },
                "CampaignBundle": {
                    "type": "object",
                    "required": ["spec"],
                    "additionalProperties": false,
                    "properties": {
                        "spec": { "type": "string", "description": "the spec's text" },
                        "format": { "enum": ["yaml", "json"], "default": "yaml" },
                        "source": { "type": "string", "description": "the spec's file name", "maxLength": 1024 },
                        "files": {
                            "type": "object",
                            "maxProperties": 512,
                            "propertyNames": { "minLength": 1, "maxLength": 1024 },
                            "description": "logical path (relative to the spec's folder) -> file text",
                            "additionalProperties": { "type": "string" }
                        }
                    }
                }
            }
        },
        "paths": Value::Object(paths),
    })
}
