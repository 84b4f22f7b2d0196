//! The layers of ARCHITECTURE.md are crates, so Cargo rejects an import of a crate that is
//! not a dependency (`error[E0432]: unresolved import`, shown in ARCHITECTURE.md). What
//! remains to check is that the manifests only ever list the dependencies the layering
//! allows, and that nothing below the service reaches for I/O, async or HTTP crates.

use std::collections::BTreeMap;

use crate::support::repo;

/// Each workspace crate, the workspace crates it may depend on, and the outside crates it
/// may use. Below the service: numerics, the parser generator, serde and error derives, TOML
/// for settings files, and (for the public format) JSON, CSV and the OpenAPI derive; no I/O,
/// async runtime, clock or HTTP. The figures draw SVG (plotters) and rasterise it (resvg),
/// taking bytes in and giving bytes out: no I/O either.
#[allow(clippy::type_complexity)]
const ALLOWED: &[(&str, &[&str], &[&str])] = &[
    ("reasonable-base", &[], &["nalgebra", "serde", "strsim"]),
    (
        "reasonable-dsl",
        &["reasonable-base"],
        &["pest", "pest_derive", "thiserror"],
    ),
    ("reasonable-sim", &["reasonable-base"], &["serde"]),
    (
        "reasonable-plan",
        &["reasonable-base"],
        &["serde", "thiserror"],
    ),
    (
        "reasonable-control",
        &["reasonable-base", "reasonable-sim", "reasonable-plan"],
        &["clarabel", "serde"],
    ),
    (
        "reasonable-supervisor",
        &[
            "reasonable-base",
            "reasonable-dsl",
            "reasonable-sim",
            "reasonable-plan",
            "reasonable-control",
        ],
        // rand: the seeded generator of stochastic runs (no OS entropy, no clock).
        &["serde", "toml", "rand"],
    ),
    (
        "reasonable-format",
        &[
            "reasonable-base",
            "reasonable-dsl",
            "reasonable-sim",
            "reasonable-plan",
            "reasonable-control",
            "reasonable-supervisor",
        ],
        &["serde", "serde_json", "utoipa", "csv"],
    ),
    (
        "reasonable-figures",
        &["reasonable-format", "reasonable-supervisor"],
        &["serde_json", "thiserror", "plotters", "resvg"],
    ),
    (
        "reasonable-service",
        &[
            "reasonable-base",
            "reasonable-dsl",
            "reasonable-supervisor",
            "reasonable-format",
            "reasonable-figures",
        ],
        &[
            "serde",
            "serde_json",
            "thiserror",
            "axum",
            "tokio",
            "tokio-stream",
            "futures",
            "tower-http",
            "hyper",
            "hyper-util",
            "tower",
            "http-body-util",
            "utoipa",
            "utoipa-axum",
            "tracing",
            "rusqlite",
            "ciborium",
        ],
    ),
];

fn manifests() -> BTreeMap<String, toml::Table> {
    let mut out = BTreeMap::new();
    for entry in std::fs::read_dir(repo().join("crates")).unwrap() {
        let path = entry.unwrap().path().join("Cargo.toml");
        let manifest: toml::Table = std::fs::read_to_string(&path).unwrap().parse().unwrap();
        let name = manifest["package"]["name"].as_str().unwrap().to_owned();
        out.insert(name, manifest);
    }
    out
}

fn dependencies(manifest: &toml::Table) -> Vec<String> {
    manifest
        .get("dependencies")
        .and_then(|d| d.as_table())
        .map(|d| d.keys().cloned().collect())
        .unwrap_or_default()
}

#[test]
fn every_crate_depends_only_on_the_layers_allowed_below_it() {
    let manifests = manifests();
    for (name, manifest) in &manifests {
        let Some((_, layers, outside)) = ALLOWED.iter().find(|(n, _, _)| n == name) else {
            panic!("{name} is not in the layer table of this test and ARCHITECTURE.md");
        };
        for dep in dependencies(manifest) {
            let allowed = if dep.starts_with("reasonable") {
                layers
            } else {
                outside
            };
            assert!(
                allowed.contains(&dep.as_str()),
                "{name} depends on {dep}, which its layer may not use"
            );
        }
    }
    assert_eq!(manifests.len(), ALLOWED.len(), "every layer is a crate");
}

#[test]
fn the_language_and_the_simulator_know_nothing_of_each_other() {
    let manifests = manifests();
    let deps = |name: &str| dependencies(&manifests[name]);
    assert!(!deps("reasonable-sim").contains(&"reasonable-dsl".to_owned()));
    assert!(!deps("reasonable-plan").contains(&"reasonable-sim".to_owned()));
    let mut dsl = deps("reasonable-dsl");
    dsl.sort();
    assert_eq!(dsl, ["pest", "pest_derive", "reasonable-base", "thiserror"]);
}
