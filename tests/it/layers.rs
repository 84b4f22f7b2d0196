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
        "reasonable-drive",
        &[
            "reasonable-base",
            "reasonable-sim",
            "reasonable-plan",
            "reasonable-control",
        ],
        &[],
    ),
    // The supervisor proper knows the language and nothing of the world it supervises.
    (
        "reasonable-supervisor",
        &["reasonable-base", "reasonable-dsl"],
        &["serde"],
    ),
    (
        "reasonable-episode",
        &[
            "reasonable-base",
            "reasonable-dsl",
            "reasonable-sim",
            "reasonable-plan",
            "reasonable-control",
            "reasonable-drive",
            "reasonable-supervisor",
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
            "reasonable-episode",
        ],
        &["serde", "serde_json", "utoipa", "csv"],
    ),
    (
        "reasonable-figures",
        &["reasonable-format", "reasonable-episode"],
        &["serde_json", "thiserror", "plotters", "resvg"],
    ),
    (
        "reasonable-service",
        &[
            "reasonable-base",
            "reasonable-dsl",
            "reasonable-supervisor",
            "reasonable-episode",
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
            "tokio-postgres",
            "deadpool-postgres",
            "ciborium",
            // The session cookie's random id; the accept loop's socket options (issue 26).
            "getrandom",
            "socket2",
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

/// The module a `crate::a::b::c` path names in a crate whose sources are `files` (module paths
/// such as `a::b`, `""` for the root): the longest prefix that is a module of its own file.
fn module_of(path: &[&str], files: &BTreeMap<String, String>) -> Option<String> {
    (1..=path.len())
        .rev()
        .map(|n| path[..n].join("::"))
        .find(|m| files.contains_key(m))
}

/// Every `crate::...` path written in a file's code (its `#[cfg(test)]` module aside: tests
/// may reach anywhere), as its segments.
fn crate_paths(source: &str) -> Vec<Vec<String>> {
    let code = source
        .find("#[cfg(test)]\nmod tests")
        .map_or(source, |i| &source[..i]);
    let mut out = Vec::new();
    for line in code.lines().filter(|l| !l.trim_start().starts_with("//")) {
        let mut rest = line;
        while let Some(i) = rest.find("crate::") {
            let after = &rest[i + "crate::".len()..];
            // `use crate::{a::X, b::Y}`: each item of the group.
            let group = after.strip_prefix('{');
            let segments = |text: &str| -> Vec<String> {
                text.split("::")
                    .map(|s| {
                        s.chars()
                            .take_while(|c| c.is_alphanumeric() || *c == '_')
                            .collect::<String>()
                    })
                    .take_while(|s| !s.is_empty())
                    .collect()
            };
            match group {
                Some(items) => {
                    let items = items.split('}').next().unwrap_or("");
                    out.extend(items.split(',').map(|item| segments(item.trim())));
                }
                None => out.push(segments(after)),
            }
            rest = after;
        }
    }
    out
}

/// A file's module path from its place under `src/`: `lib.rs` is the root, `a/mod.rs` and
/// `a.rs` are `a`, `a/b.rs` is `a::b`.
fn module_path(relative: &std::path::Path) -> String {
    let mut parts: Vec<String> = relative
        .iter()
        .map(|p| p.to_string_lossy().trim_end_matches(".rs").to_owned())
        .collect();
    if matches!(
        parts.last().map(String::as_str),
        Some("mod" | "lib" | "main")
    ) {
        parts.pop();
    }
    parts.join("::")
}

fn rust_files(dir: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// Which modules each module of a crate imports (by `crate::` paths; the root, whose
/// `mod` lines declare every module, and a module's own submodules aside).
fn import_edges(files: &BTreeMap<String, String>) -> BTreeMap<String, Vec<String>> {
    let mut edges: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for (module, source) in files {
        for path in crate_paths(source) {
            let segments: Vec<&str> = path.iter().map(String::as_str).collect();
            if let Some(target) = module_of(&segments, files)
                && target != *module
                && !target.is_empty()
                && !target.starts_with(&format!("{module}::"))
            {
                edges.entry(module.clone()).or_default().push(target);
            }
        }
    }
    edges
}

/// A cycle in the graph of imports between the modules of one crate, if any.
fn import_cycle(edges: &BTreeMap<String, Vec<String>>) -> Option<Vec<String>> {
    fn visit(
        node: &str,
        edges: &BTreeMap<String, Vec<String>>,
        stack: &mut Vec<String>,
        done: &mut std::collections::BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(i) = stack.iter().position(|n| n == node) {
            let mut cycle = stack[i..].to_vec();
            cycle.push(node.to_owned());
            return Some(cycle);
        }
        if done.contains(node) {
            return None;
        }
        stack.push(node.to_owned());
        for next in edges.get(node).into_iter().flatten() {
            if let Some(cycle) = visit(next, edges, stack, done) {
                return Some(cycle);
            }
        }
        stack.pop();
        done.insert(node.to_owned());
        None
    }
    let mut done = std::collections::BTreeSet::new();
    edges
        .keys()
        .find_map(|n| visit(n, edges, &mut Vec::new(), &mut done))
}

#[test]
fn no_two_modules_of_a_crate_import_each_other_even_through_others() {
    let mut crates: Vec<std::path::PathBuf> = std::fs::read_dir(repo().join("crates"))
        .unwrap()
        .map(|e| e.unwrap().path().join("src"))
        .collect();
    crates.push(repo().join("src"));
    for src in crates {
        let mut paths = Vec::new();
        rust_files(&src, &mut paths);
        let files: BTreeMap<String, String> = paths
            .iter()
            .map(|p| {
                (
                    module_path(p.strip_prefix(&src).unwrap()),
                    std::fs::read_to_string(p).unwrap(),
                )
            })
            .collect();
        if let Some(cycle) = import_cycle(&import_edges(&files)) {
            panic!(
                "{}: the modules {} import each other",
                src.display(),
                cycle.join(" -> ")
            );
        }
    }
}

#[test]
fn the_import_cycle_check_finds_a_cycle_through_a_group_import() {
    let files: BTreeMap<String, String> = [
        ("a", "use crate::{b::B, c};"),
        ("b", "pub struct B; fn f() { crate::c::g(); }"),
        ("c", "use crate::a::A;"),
        ("", "mod a; mod b; mod c;"),
    ]
    .into_iter()
    .map(|(m, s)| (m.to_owned(), s.to_owned()))
    .collect();
    let cycle = import_cycle(&import_edges(&files)).expect("a -> b -> c -> a");
    assert_eq!(cycle.first(), cycle.last());
    assert!(cycle.len() >= 3, "{cycle:?}");
}
