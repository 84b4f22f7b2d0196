//! The layering rule of ARCHITECTURE.md, enforced mechanically: a module may use only the
//! layers above it. Scans `crate::<layer>` paths in every source file.

use std::fs;
use std::path::{Path, PathBuf};

/// Top to bottom. A layer may depend on every layer *before* it in this list.
const LAYERS: &[&str] = &[
    "geom",
    "settings",
    "dsl",
    "sim",
    "plan",
    "control",
    "supervisor",
    "store",
    "runtime",
    "server",
    "cli",
];

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The layer a source file belongs to: `src/<layer>.rs` or `src/<layer>/...`.
fn layer_of(src: &Path, file: &Path) -> Option<&'static str> {
    let rel = file.strip_prefix(src).ok()?;
    let first = rel.components().next()?.as_os_str().to_str()?;
    let name = first.strip_suffix(".rs").unwrap_or(first);
    LAYERS.iter().copied().find(|l| *l == name)
}

/// The `crate::<layer>` uses in `text` that break the rule for a file of `layer`.
fn violations_in(layer: &str, text: &str) -> Vec<(usize, String)> {
    let rank = LAYERS
        .iter()
        .position(|l| *l == layer)
        .expect("layer is listed");
    let mut found = Vec::new();
    for (line_no, line) in text.lines().enumerate() {
        let code = line.split("//").next().unwrap_or("");
        for (i, _) in code.match_indices("crate::") {
            let rest = &code[i + "crate::".len()..];
            let used: String = rest
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            if LAYERS
                .iter()
                .position(|l| *l == used)
                .is_some_and(|r| r > rank)
            {
                found.push((line_no + 1, used));
            }
        }
    }
    found
}

#[test]
fn every_module_uses_only_the_layers_above_it() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files.sort();
    assert!(
        files.len() > 5,
        "found too few source files under {}",
        src.display()
    );
    let mut violations = Vec::new();
    for file in &files {
        let Some(layer) = layer_of(&src, file) else {
            continue;
        };
        let text = fs::read_to_string(file).expect("source file is readable");
        for (line, used) in violations_in(layer, &text) {
            let rel = file
                .strip_prefix(&src)
                .unwrap_or(file)
                .display()
                .to_string();
            violations.push(format!(
                "{rel}:{line}: `{layer}` uses `{used}`, a layer below it"
            ));
        }
    }
    assert!(
        violations.is_empty(),
        "layering violations:\n{}",
        violations.join("\n")
    );
}

#[test]
fn the_scan_flags_downward_uses_only() {
    let text = "use crate::geom::Pose;\nuse crate::server::router; // crate::cli in a comment\n";
    assert_eq!(violations_in("dsl", text), vec![(2, "server".to_owned())]);
    assert!(violations_in("cli", text).is_empty());
}
