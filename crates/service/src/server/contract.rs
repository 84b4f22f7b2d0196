//! What the handlers' annotations do not say, added to the OpenAPI document in one place:
//! the bearer security scheme, the statuses sent before a handler runs (by the access
//! checks, the body reader, the accept loop) on every operation they can reach, and for
//! every error response the problem types it may carry (its schema is the `Problem` with
//! `type` one of them), so that a client, and schemathesis, can check each one.
//!
//! A 405 (a method a path does not have) belongs to no operation: the document's
//! description says so, and `Allow` lists the methods.

use serde_json::{Value, json};

use super::error::{PROBLEMS, ProblemType};

/// A response the service sends before a handler runs: its status, the name of its entry
/// in `components/responses`, what it means, its problem types.
type Common = (
    &'static str,
    &'static str,
    &'static str,
    &'static [&'static str],
);

/// The responses every operation may get.
const EVERY_OPERATION: &[Common] = &[
    (
        "400",
        "Malformed",
        "The request cannot be read: a bad query parameter or header, or more than one `Host`",
        &["malformed-request"],
    ),
    (
        "414",
        "UriTooLong",
        "The path and query exceed `--max-uri-bytes`",
        &["uri-too-long"],
    ),
    (
        "421",
        "HostNotAllowed",
        "The `Host` is not one the server answers for (`--allowed-hosts`)",
        &["host-not-allowed"],
    ),
    (
        "431",
        "HeadersTooLarge",
        "The headers exceed `--max-header-bytes` or `--max-headers`",
        &["headers-too-large"],
    ),
    ("500", "Internal", "The server failed", &["internal"]),
    (
        "503",
        "TooManyConnections",
        "The server holds `--max-connections` connections and none can be freed for this \
         client; see `Retry-After`",
        &["too-many-connections"],
    ),
];

/// The response of a write, or of an operation of `/v1`, with tokens (`--token-file`).
const UNAUTHORIZED: Common = (
    "401",
    "Unauthorized",
    "A token is needed (the server has `--token-file`): for every write, and for reads of \
     run data under `--auth-reads`",
    &["unauthorized"],
);

/// The response of a write from a browser's page of another site.
const CROSS_SITE: Common = (
    "403",
    "CrossSite",
    "A browser's write from a page of another site",
    &["cross-site"],
);

/// The response of an operation with a body that is not sent in time.
const REQUEST_TIMEOUT: Common = (
    "408",
    "RequestTimeout",
    "The body did not arrive within `--body-timeout-s`",
    &["request-timeout"],
);

/// The problem types an operation's handler may answer `status` with (besides those every
/// operation may get).
fn handler_problems(method: &str, path: &str, status: &str) -> &'static [&'static str] {
    match (status, method, path) {
        ("400", ..) => &["malformed-request"],
        ("404", ..) => &["not-found"],
        ("406", ..) => &["not-acceptable"],
        ("409", _, "/v1/runs/{id}/figures/{file}" | "/v1/runs/{id}/explain") => &["no-steps-yet"],
        ("409", ..) => &["run-ended"],
        ("413", ..) => &["payload-too-large"],
        ("415", ..) => &["unsupported-media-type"],
        ("422", "post", "/v1/runs") => &[
            "invalid-request",
            "invalid-scenario",
            "invalid-stakeholders",
            "invalid-overrides",
            "limit-exceeded",
        ],
        ("422", "post", "/v1/evaluate") => &[
            "invalid-request",
            "invalid-scenario",
            "invalid-stakeholders",
            "limit-exceeded",
        ],
        ("422", "post", "/v1/stakeholders/check") => &["invalid-request", "limit-exceeded"],
        ("422", "get", "/v1/runs/{id}/explain") => &["invalid-request", "invalid-stakeholders"],
        ("422", ..) => &["invalid-request"],
        ("503", "post", "/v1/runs") => &["at-capacity", "shutting-down"],
        ("503", "post", "/v1/evaluate") | ("503", "get", "/v1/runs/{id}/figures/{file}") => {
            &["busy"]
        }
        ("507", ..) => &["storage-full"],
        _ => &[],
    }
}

fn problem(slug: &str) -> Option<&'static ProblemType> {
    PROBLEMS.iter().find(|p| p.slug == slug)
}

/// Who must present a token, on the server the document describes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(super) struct Auth {
    /// The server has tokens: every write needs one.
    pub writes: bool,
    /// And reads of run data (`--auth-reads`).
    pub reads: bool,
}

/// Completes `doc` (the generated document, as JSON) for a server where `auth` holds: see
/// the module docs. An operation whose token is not needed has it optional.
pub(super) fn complete(doc: &mut Value, auth: Auth) {
    doc["components"]["securitySchemes"] = json!({
        "bearer": {
            "type": "http",
            "scheme": "bearer",
            "description": "A token of the server's `--token-file`. Without a token file \
                none is needed; with one, every write needs one, and so do reads of run data \
                under `--auth-reads`."
        }
    });
    if let Some(description) = doc["info"]["description"].as_str() {
        doc["info"]["description"] = Value::from(format!(
            "{description}\n\nA method a path does not have is a 405 `method-not-allowed` \
             problem, with `Allow` listing the methods it has."
        ));
    }
    for (status, name, description, slugs) in
        EVERY_OPERATION
            .iter()
            .chain([&UNAUTHORIZED, &CROSS_SITE, &REQUEST_TIMEOUT])
    {
        let mut response = json!({ "description": description });
        describe(&mut response, status, slugs);
        doc["components"]["responses"][*name] = response;
    }
    let Some(paths) = doc["paths"].as_object_mut() else {
        return;
    };
    for (path, item) in paths.iter_mut() {
        let Some(item) = item.as_object_mut() else {
            continue;
        };
        for (method, op) in item.iter_mut() {
            complete_operation(method, path, op, auth);
        }
    }
}

fn complete_operation(method: &str, path: &str, op: &mut Value, auth: Auth) {
    let write = matches!(method, "post" | "put" | "patch" | "delete");
    // Every write needs the token (`/dashboard/session` too); reads only under `/v1`.
    let api = path.starts_with("/v1/") || write;
    let body = op.get("requestBody").is_some();
    if api {
        let required = if write { auth.writes } else { auth.reads };
        op["security"] = if required {
            json!([{ "bearer": [] }])
        } else {
            json!([{ "bearer": [] }, {}])
        };
    }
    let mut added: Vec<&Common> = EVERY_OPERATION.iter().collect();
    if api {
        added.push(&UNAUTHORIZED);
    }
    if write {
        added.push(&CROSS_SITE);
    }
    if body {
        added.push(&REQUEST_TIMEOUT);
    }
    let Some(responses) = op["responses"].as_object_mut() else {
        return;
    };
    // The handler's own error responses: with the problem types of both.
    for (status, response) in responses.iter_mut() {
        if !(status.starts_with('4') || status.starts_with('5')) {
            continue;
        }
        let mut slugs: Vec<&str> = handler_problems(method, path, status).to_vec();
        for (s, _, description, common) in &added {
            if s == status {
                slugs.extend(common.iter());
                // The handler's own 503s, and the connection bound's.
                let own = response["description"].as_str().unwrap_or("");
                response["description"] = Value::from(format!("{own}; or {description}"));
            }
        }
        describe(response, status, &slugs);
    }
    for (status, name, _, _) in added {
        if !responses.contains_key(*status) {
            responses.insert(
                (*status).to_owned(),
                json!({ "$ref": format!("#/components/responses/{name}") }),
            );
        }
    }
}

/// An error response's content (a `Problem` whose `type` is one of `slugs`), the types in
/// its description, and its headers.
fn describe(response: &mut Value, status: &str, slugs: &[&str]) {
    let mut slugs = slugs.to_vec();
    slugs.sort_unstable();
    slugs.dedup();
    let types: Vec<String> = slugs
        .iter()
        .filter_map(|s| problem(s))
        .map(|p| format!("/docs#problem-{}", p.slug))
        .collect();
    response["content"] = json!({
        "application/problem+json": {
            "schema": {
                "allOf": [
                    { "$ref": "#/components/schemas/Problem" },
                    { "type": "object", "properties": { "type": { "enum": types } } }
                ]
            }
        }
    });
    let named: Vec<String> = slugs.iter().map(|s| format!("`{s}`")).collect();
    let description = response["description"].as_str().unwrap_or("").to_owned();
    response["description"] = Value::from(format!("{description} (problem: {})", named.join(", ")));
    match status {
        "401" => {
            response["headers"]["WWW-Authenticate"] = json!({
                "schema": { "type": "string" },
                "description": "`Bearer`"
            });
        }
        "503" | "507" if response["headers"].get("Retry-After").is_none() => {
            response["headers"]["Retry-After"] = json!({
                "schema": { "type": "integer" },
                "description": "Seconds until the request may succeed"
            });
        }
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_problem_type_named_in_the_contract_exists() {
        for status in [
            "400", "404", "406", "409", "413", "415", "422", "503", "507",
        ] {
            for (method, path) in [
                ("post", "/v1/runs"),
                ("post", "/v1/evaluate"),
                ("post", "/v1/stakeholders/check"),
                ("get", "/v1/runs/{id}/explain"),
                ("get", "/v1/runs/{id}/figures/{file}"),
                ("delete", "/v1/runs/{id}"),
            ] {
                for slug in handler_problems(method, path, status) {
                    assert!(problem(slug).is_some(), "{slug}");
                }
            }
        }
        for (_, _, _, slugs) in
            EVERY_OPERATION
                .iter()
                .chain([&UNAUTHORIZED, &CROSS_SITE, &REQUEST_TIMEOUT])
        {
            for slug in *slugs {
                assert!(problem(slug).is_some(), "{slug}");
            }
        }
    }
}
