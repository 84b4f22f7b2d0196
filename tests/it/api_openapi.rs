//! `api/openapi.json` is the generated OpenAPI document, committed. This test fails when they
//! differ; regenerate on purpose with `BLESS=1 cargo test --test it api_openapi`.

use std::path::Path;

#[test]
fn the_committed_openapi_document_is_the_generated_one() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("api/openapi.json");
    let generated = reasonable_service::server::openapi_json();
    if std::env::var_os("BLESS").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, &generated).unwrap();
        return;
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == generated,
        "api/openapi.json is stale (or missing): the API changed. Review the change, then \
         regenerate it with `BLESS=1 cargo test --test it api_openapi` and commit it."
    );
}

#[test]
fn every_operation_is_documented_with_its_errors() {
    let spec: serde_json::Value =
        serde_json::from_str(&reasonable_service::server::openapi_json()).unwrap();
    let mut operations = 0;
    for (path, item) in spec["paths"].as_object().unwrap() {
        for (method, op) in item.as_object().unwrap() {
            operations += 1;
            let where_ = format!("{method} {path}");
            assert!(
                op["summary"].as_str().is_some_and(|s| !s.is_empty()),
                "{where_}: summary"
            );
            assert!(op["tags"].is_array(), "{where_}: tag");
            let responses = op["responses"].as_object().unwrap();
            assert!(
                responses.keys().any(|s| s.starts_with('2')),
                "{where_}: a success"
            );
            if path.contains("{id}") {
                assert!(
                    responses.contains_key("404"),
                    "{where_}: 404 for an unknown run"
                );
            }
            // Requests with a body (a cancel has none).
            if method == "post" && op["requestBody"].is_object() {
                for status in ["400", "413", "415", "422"] {
                    assert!(responses.contains_key(status), "{where_}: {status}");
                }
            }
            // What every request may get before a handler runs; a token on `/v1` and on
            // every write (`/dashboard/session` too).
            let mut sent_by_all = vec!["400", "414", "421", "431", "500", "503"];
            if path.starts_with("/v1/") || method != "get" {
                sent_by_all.push("401");
                assert!(op["security"].is_array(), "{where_}: security");
            }
            if method != "get" {
                sent_by_all.push("403");
            }
            if op["requestBody"].is_object() {
                sent_by_all.push("408");
            }
            for status in sent_by_all {
                assert!(responses.contains_key(status), "{where_}: {status}");
            }
            for (status, r) in responses {
                if status.starts_with('4') || status.starts_with('5') {
                    let r = resolve(&spec, r);
                    let schema = &r["content"]["application/problem+json"]["schema"];
                    assert!(schema.is_object(), "{where_}: {status} is problem+json");
                    // Its problem types, each one the service has.
                    let types = schema["allOf"][1]["properties"]["type"]["enum"]
                        .as_array()
                        .unwrap_or_else(|| panic!("{where_}: {status} names its problem types"));
                    assert!(!types.is_empty(), "{where_}: {status}");
                    for t in types {
                        let slug = t.as_str().unwrap().trim_start_matches("/docs#problem-");
                        assert!(
                            reasonable_service::server::PROBLEMS
                                .iter()
                                .any(|p| p.slug == slug && p.status.as_str() == status),
                            "{where_}: {status} names `{slug}`, not a problem of that status"
                        );
                    }
                }
            }
        }
    }
    // 15: `POST /v1/runs/{id}/cancel` joined the 14 (`DELETE /v1/runs/{id}` now deletes);
    // 16: `GET /v1/runs/{id}/figures/{file}`; 18: `POST` and `DELETE /dashboard/session`.
    assert_eq!(operations, 18);
    assert_eq!(
        spec["components"]["securitySchemes"]["bearer"]["scheme"],
        "bearer"
    );
    // No reference points nowhere (the figures' `compare` once named a schema `u64`).
    every_ref_resolves(&spec, &spec);
}

/// The dashboard's session is part of the contract: opening it needs the token (401 without
/// one on a server with tokens) and sets the cookie, documented as `Set-Cookie` on its 204;
/// ending it clears the cookie.
#[test]
fn the_dashboard_session_is_in_the_contract() {
    let spec: serde_json::Value =
        serde_json::from_str(&reasonable_service::server::openapi_json()).unwrap();
    let item = &spec["paths"]["/dashboard/session"];
    for method in ["post", "delete"] {
        let op = &item[method];
        assert!(op.is_object(), "{method} /dashboard/session is documented");
        assert_eq!(
            op["security"][0]["bearer"],
            serde_json::json!([]),
            "{method}"
        );
        let responses = op["responses"].as_object().unwrap();
        assert!(
            responses["204"]["headers"]["Set-Cookie"].is_object(),
            "{method}: the cookie it sets"
        );
        for status in ["401", "403"] {
            assert!(responses.contains_key(status), "{method}: {status}");
        }
        assert!(op.get("requestBody").is_none(), "{method}: no body");
    }
    assert!(
        item["post"]["description"]
            .as_str()
            .is_some_and(|d| d.contains("HttpOnly") && d.contains("SameSite=Strict")),
        "the cookie's attributes are said"
    );
}

/// `r`, or what its `$ref` names.
fn resolve<'a>(spec: &'a serde_json::Value, r: &'a serde_json::Value) -> &'a serde_json::Value {
    match r["$ref"].as_str() {
        Some(target) => spec
            .pointer(target.trim_start_matches('#'))
            .unwrap_or_else(|| panic!("{target} does not exist")),
        None => r,
    }
}

fn every_ref_resolves(spec: &serde_json::Value, at: &serde_json::Value) {
    match at {
        serde_json::Value::Object(map) => {
            if let Some(target) = map.get("$ref").and_then(|t| t.as_str()) {
                assert!(
                    spec.pointer(target.trim_start_matches('#')).is_some(),
                    "a dangling reference: {target}"
                );
            }
            map.values().for_each(|v| every_ref_resolves(spec, v));
        }
        serde_json::Value::Array(items) => items.iter().for_each(|v| every_ref_resolves(spec, v)),
        _ => {}
    }
}
