//! The layers of ARCHITECTURE.md are crates, so Cargo rejects an import of a crate that is not
//! a dependency (`error[E0433]: failed to resolve: use of unresolved module or unlinked crate
//! `reasonable_supervisor``, shown in ARCHITECTURE.md). What remains to check is that the
//! manifests only ever list the dependencies the layering allows, and that nothing below the
//! service reaches for I/O, async or HTTP crates.

use std::collections::BTreeMap;

use crate::support::repo;

/// Each workspace crate and the workspace crates it may depend on.
const ALLOWED: &[(&str, &[&str])] = &[
    ("reasonable-base", &[]),
    ("reasonable-dsl", &["reasonable-base"]),
    ("reasonable-sim", &["reasonable-base"]),
    ("reasonable-plan", &["reasonable-base"]),
    (
        "reasonable-control",
        &["reasonable-base", "reasonable-sim", "reasonable-plan"],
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
    ),
    (
        "reasonable-format",
        &[
            "reasonable-base",
            "reasonable-dsl",
            "reasonable-plan",
            "reasonable-control",
            "reasonable-supervisor",
        ],
    ),
    (
        "reasonable-service",
        &[
            "reasonable-base",
            "reasonable-dsl",
            "reasonable-supervisor",
            "reasonable-format",
        ],
    ),
];

/// The outside crates the core (everything below the service) may use: numerics, the
/// parser generator, serde and error derives. No I/O, async runtime, clock or HTTP.
const CORE_EXTERNAL: &[&str] = &[
    "nalgebra",
    "clarabel",
    "pest",
    "pest_derive",
    "strsim",
    "serde",
    "serde_json",
    "toml",
    "thiserror",
    "utoipa",
    "csv",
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
    let allowed: BTreeMap<&str, &[&str]> = ALLOWED.iter().copied().collect();
    for (name, manifest) in &manifests {
        let Some(may_use) = allowed.get(name.as_str()) else {
            panic!("{name} is not in the layer table of this test and ARCHITECTURE.md");
        };
        for dep in dependencies(manifest) {
            if dep.starts_with("reasonable") {
                assert!(
                    may_use.contains(&dep.as_str()),
                    "{name} depends on {dep}, which its layer may not use"
                );
            } else if name != "reasonable-service" {
                assert!(
                    CORE_EXTERNAL.contains(&dep.as_str()),
                    "{name} (below the service) depends on {dep}"
                );
            }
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
