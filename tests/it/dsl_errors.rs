//! Data-driven diagnostics tests.
//!
//! - `tests/data/err/X.reasons`: broken files. The first line says where the first error is,
//!   `// expect: CODE at LINE:COL`; `reasonable check` must exit 1, its first error must be
//!   that code at that place, and its whole stderr must equal the snapshot `X.stderr`.
//! - `tests/data/warn/X.reasons`: compile with warnings only (exit 0), stderr snapshot too.
//! - `tests/data/ok/X.reasons`: compile with no diagnostic at all (exit 0).
//!
//! Snapshots are written, on purpose only, with `BLESS=1 cargo test --test it dsl_errors`.
//! Inputs too large or too odd to commit (empty, 10 000-deep, 5 MB) are generated here.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use reasonable_base::text::Source;
use reasonable_dsl::{MAX_NESTING, Vocabulary, compile};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn check(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_reasonable"))
        .current_dir(root())
        .arg("check")
        .args(args)
        .output()
        .expect("run reasonable")
}

fn files(dir: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root().join(dir))
        .expect("data dir")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "reasons"))
        .collect();
    v.sort();
    v
}

fn blessing() -> bool {
    std::env::var_os("BLESS").is_some_and(|v| v != "0")
}

/// Compares `actual` with the snapshot next to `input` (or writes it when blessing).
fn snapshot(input: &Path, actual: &str, failures: &mut Vec<String>) {
    let snap = input.with_extension("stderr");
    if blessing() {
        std::fs::write(&snap, actual).expect("write snapshot");
        return;
    }
    match std::fs::read_to_string(&snap) {
        Ok(expected) if expected == actual => {}
        Ok(expected) => failures.push(format!(
            "{}: stderr differs from its snapshot (BLESS=1 to update)\n--- expected\n{expected}\n--- actual\n{actual}",
            input.display()
        )),
        Err(_) => failures.push(format!(
            "{}: no snapshot {} (BLESS=1 to create)",
            input.display(),
            snap.display()
        )),
    }
}

fn rel(p: &Path) -> String {
    p.strip_prefix(root()).unwrap_or(p).display().to_string()
}

#[test]
fn broken_files_report_the_right_error_at_the_right_place() {
    let inputs = files("tests/data/err");
    let mut codes = std::collections::BTreeSet::new();
    let mut failures = Vec::new();
    for input in &inputs {
        let name = rel(input);
        let bytes = std::fs::read(input).expect("read");
        let first_line =
            String::from_utf8_lossy(bytes.split(|&b| b == b'\n').next().unwrap_or(&[]))
                .into_owned();
        let Some(expect) = first_line.strip_prefix("// expect: ") else {
            failures.push(format!(
                "{name}: first line must be `// expect: CODE at L:C`"
            ));
            continue;
        };
        let Some((code, at)) = expect.trim().split_once(" at ") else {
            failures.push(format!("{name}: cannot read expectation `{expect}`"));
            continue;
        };
        codes.insert(code.to_string());
        let out = check(&[&name]);
        let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
        if out.status.code() != Some(1) {
            failures.push(format!(
                "{name}: exit code {:?}, expected 1\n{stderr}",
                out.status.code()
            ));
        }
        if stderr.contains("panicked") {
            failures.push(format!("{name}: panicked\n{stderr}"));
        }
        // The first error printed is the expected one, at the expected place.
        let first_error = stderr.lines().position(|l| l.starts_with("error["));
        let header = first_error
            .and_then(|i| stderr.lines().nth(i))
            .unwrap_or("");
        let location = first_error
            .and_then(|i| stderr.lines().nth(i + 1))
            .unwrap_or("");
        if !header.starts_with(&format!("error[{code}]")) {
            failures.push(format!(
                "{name}: first error is `{header}`, expected {code}"
            ));
        }
        let want_loc = format!("--> {name}:{at}");
        if location.trim() != want_loc {
            failures.push(format!(
                "{name}: first error is at `{}`, expected `{want_loc}`",
                location.trim()
            ));
        }
        snapshot(input, &stderr, &mut failures);
    }
    assert!(
        inputs.len() >= 15,
        "want at least 15 broken files, found {}",
        inputs.len()
    );
    assert!(
        codes.len() >= 15,
        "want at least 15 distinct error codes, found {codes:?}"
    );
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

#[test]
fn every_error_in_a_file_is_reported_in_one_pass() {
    let out = check(&["tests/data/err/many_errors.reasons"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let codes: Vec<&str> = stderr
        .lines()
        .filter_map(|l| l.strip_prefix("error["))
        .filter_map(|l| l.split(']').next())
        .collect();
    // threshold, unknown name, m + s, exp of metres, unknown term in the score.
    assert_eq!(
        codes,
        vec!["E0103", "E0201", "E0301", "E0302", "E0108"],
        "{stderr}"
    );
    assert!(stderr.contains("checked 1 file: 5 errors"), "{stderr}");
}

#[test]
fn warnings_only_files_pass_with_snapshot() {
    let mut failures = Vec::new();
    let inputs = files("tests/data/warn");
    assert!(!inputs.is_empty());
    for input in &inputs {
        let name = rel(input);
        let out = check(&[&name]);
        let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
        if out.status.code() != Some(0) {
            failures.push(format!(
                "{name}: exit code {:?}, expected 0\n{stderr}",
                out.status.code()
            ));
        }
        if !stderr.contains("warning[") {
            failures.push(format!("{name}: expected a warning\n{stderr}"));
        }
        snapshot(input, &stderr, &mut failures);
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

#[test]
fn valid_examples_compile_cleanly() {
    let vocab = Vocabulary::standard();
    let inputs = files("tests/data/ok");
    assert!(!inputs.is_empty());
    for input in &inputs {
        let text = std::fs::read_to_string(input).expect("read");
        let src = Source::new(rel(input), text);
        let c = compile(std::slice::from_ref(&src), &vocab);
        assert!(
            c.diagnostics.is_empty(),
            "{}",
            c.render(std::slice::from_ref(&src))
        );
        assert!(c.program.is_some());
    }
}

#[test]
fn the_paper_stakeholders_check_clean() {
    let mut args: Vec<String> = files("stakeholders").iter().map(|p| rel(p)).collect();
    assert_eq!(args.len(), 3);
    args.sort();
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let out = check(&refs);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    assert_eq!(
        stderr.trim(),
        "checked 3 files: 3 stakeholders, no problems"
    );
    // A directory stands for its `.reasons` files.
    let out = check(&["stakeholders"]);
    assert_eq!(out.status.code(), Some(0));
}

// ---- generated inputs ----------------------------------------------------------------------

fn write_temp(name: &str, bytes: &[u8]) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join(name);
    std::fs::write(&path, bytes).expect("write");
    (dir, path)
}

fn check_path(path: &Path) -> (Option<i32>, String, Duration) {
    let start = Instant::now();
    let out = check(&[&path.display().to_string()]);
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
        start.elapsed(),
    )
}

fn assert_error_at(stderr: &str, code: &str, path: &Path, line: usize, col: usize) {
    assert!(stderr.contains(&format!("error[{code}]")), "{stderr}");
    assert!(
        stderr.contains(&format!("--> {}:{line}:{col}", path.display())),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn empty_file() {
    let (_d, path) = write_temp("empty.reasons", b"");
    let (code, stderr, _) = check_path(&path);
    assert_eq!(code, Some(1));
    assert_error_at(&stderr, "E0005", &path, 1, 1);
}

#[test]
fn parentheses_nested_ten_thousand_deep() {
    let depth = 10_000;
    let text = format!(
        "stakeholder s \"S\" {{\n  reason r \"r\" = {}1{}\n  score = product(r)\n}}\n",
        "(".repeat(depth),
        ")".repeat(depth)
    );
    let (_d, path) = write_temp("deep.reasons", text.as_bytes());
    let (code, stderr, took) = check_path(&path);
    assert_eq!(code, Some(1));
    // `  reason r "r" = ` is 17 characters; the 65th `(` is one past the limit.
    assert_error_at(&stderr, "E0003", &path, 2, 17 + MAX_NESTING + 1);
    assert!(took < Duration::from_secs(10), "took {took:?}");
}

#[test]
fn nesting_at_the_limit_is_fine() {
    let text = format!(
        "stakeholder s \"S\" {{\n  reason r \"r\" = {}1{}\n  score = product(r)\n}}\n",
        "(".repeat(MAX_NESTING),
        ")".repeat(MAX_NESTING)
    );
    let (_d, path) = write_temp("deep_ok.reasons", text.as_bytes());
    let (code, stderr, _) = check_path(&path);
    assert_eq!(code, Some(0), "{stderr}");
}

#[test]
fn else_if_chain_ten_thousand_long() {
    let mut expr = String::new();
    for _ in 0..10_000 {
        expr.push_str("if behind_vru then 1 else ");
    }
    expr.push('0');
    let text =
        format!("stakeholder s \"S\" {{\n  reason r \"r\" = {expr}\n  score = product(r)\n}}\n");
    let (_d, path) = write_temp("chain.reasons", text.as_bytes());
    let (code, stderr, _) = check_path(&path);
    assert_eq!(code, Some(1));
    let col = 17 + "if behind_vru then 1 else ".len() * MAX_NESTING + 1;
    assert_error_at(&stderr, "E0003", &path, 2, col);
}

#[test]
fn five_megabyte_file() {
    let mut text = String::from("stakeholder s \"S\" {\n");
    while text.len() < 5 * 1024 * 1024 {
        text.push_str("  // filler filler filler filler filler filler filler filler filler\n");
    }
    text.push_str("}\n");
    let (_d, path) = write_temp("huge.reasons", text.as_bytes());
    let (code, stderr, took) = check_path(&path);
    assert_eq!(code, Some(1));
    assert_error_at(&stderr, "E0001", &path, 1, 1);
    assert!(stderr.contains("the limit is 1 MiB"), "{stderr}");
    assert!(took < Duration::from_secs(10), "took {took:?}");
}

#[test]
fn a_long_flat_expression_just_under_the_limit() {
    // About 1 MiB of `1 + 1 + ...`: flat chains must not recurse per operand.
    let mut expr = String::from("0");
    while expr.len() < 1_000_000 {
        expr.push_str(" + 1");
    }
    let text = format!(
        "stakeholder s \"S\" {{\n  let big = {expr}\n  reason r \"r\" = if big > 5 then 0 else 1\n  score = product(r)\n}}\n"
    );
    let (_d, path) = write_temp("flat.reasons", text.as_bytes());
    let (code, stderr, took) = check_path(&path);
    assert_eq!(code, Some(0), "{stderr}");
    assert!(took < Duration::from_secs(30), "took {took:?}");
}

#[test]
fn duplicate_stakeholder_across_files() {
    let dir = tempfile::tempdir().expect("temp dir");
    let a = dir.path().join("a.reasons");
    let b = dir.path().join("b.reasons");
    let body =
        "stakeholder driver \"the driver\" {\n  reason r \"r\" = 1\n  score = product(r)\n}\n";
    std::fs::write(&a, body).expect("write");
    std::fs::write(&b, format!("// second\n{body}")).expect("write");
    let out = check(&[&a.display().to_string(), &b.display().to_string()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1));
    assert_error_at(&stderr, "E0101", &b, 2, 13);
    assert!(
        stderr.contains(&format!("the first is at {}:1:13", a.display())),
        "{stderr}"
    );
}

#[test]
fn library_never_panics_on_garbage() {
    let vocab = Vocabulary::standard();
    let samples = [
        "",
        "{",
        "}",
        "stakeholder",
        "stakeholder a",
        "stakeholder a \"",
        "stakeholder a \"A\" {",
        "stakeholder a \"A\" { reason",
        "stakeholder a \"A\" { reason r \"r\" = ",
        "((((",
        "))))",
        "\"\"\"",
        "/*",
        "*/",
        "stakeholder a \"A\" { score = product() }",
        "stakeholder a \"A\" { reason r \"r\" = 1e999 score = product(r) }",
        "stakeholder a \"A\" { reason r \"r\" = 1 m^99999999999 score = product(r) }",
        "stakeholder a \"A\" { reason r \"r\" = 1 explain \"{\" score = product(r) }",
        "stakeholder a \"A\" { reason r \"r\" = 1 explain \"}{x:.99}\" score = product(r) }",
        "stakeholder a \"\" { reason r \"\" = 1 score = geomean(r: -1) }",
        "stakeholder a \"A\" { reason r \"r\" = decay(1, 2, 3, rate: 1, above: 2, x: 3) score = min(r, r) }",
        "\u{FEFF}stakeholder a \"A\" { reason r \"r\" = 1 score = product(r) }",
        "stakeholder a \"A\" { reason r \"r\" = 1\u{0} score = product(r) }",
        "stakeholder a \"A\" { let x = ----------1 reason r \"r\" = not not not true score = product(r) }",
    ];
    for s in samples {
        let src = Source::new("g.reasons", s);
        let c = compile(std::slice::from_ref(&src), &vocab);
        // Rendering must not panic either.
        let _ = c.render(std::slice::from_ref(&src));
    }
}
