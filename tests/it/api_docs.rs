//! The curl examples of docs/api.md (and of README.md, when it has any) are executed, in
//! order, with the system `curl` against a fresh server. A fenced `sh` block holds one or
//! more commands (a line starting with `curl` begins one; the lines after it belong to it).
//! An HTML comment just before the block states what each of its commands must give:
//! `<!-- expect 201; contains: "id":1 | "mode":"supervised" -->`; without one, a 2xx status.

use std::process::Command;

use crate::support::{TestServer, repo};

/// What the docs write as the server's address.
const DOC_BASE: &str = "http://localhost:8080";

#[derive(Debug, Clone, PartialEq)]
struct Example {
    line: usize,
    command: String,
    status: Option<u16>,
    contains: Vec<String>,
}

fn parse_expect(comment: &str) -> (Option<u16>, Vec<String>) {
    let body = comment
        .trim()
        .trim_start_matches("<!--")
        .trim_end_matches("-->")
        .trim();
    let Some(rest) = body.strip_prefix("expect") else {
        return (None, Vec::new());
    };
    let (status, contains) = rest.split_once(';').unwrap_or((rest, ""));
    let status = status.trim().parse().ok();
    let contains = contains
        .trim()
        .strip_prefix("contains:")
        .map(|c| c.split(" | ").map(|s| s.trim().to_owned()).collect())
        .unwrap_or_default();
    (status, contains)
}

fn examples(markdown: &str) -> Vec<Example> {
    let mut out = Vec::new();
    let mut expect = (None, Vec::new());
    let mut lines = markdown.lines().enumerate();
    while let Some((n, line)) = lines.next() {
        let trimmed = line.trim();
        if trimmed.starts_with("<!-- expect") {
            expect = parse_expect(trimmed);
            continue;
        }
        if trimmed != "```sh" {
            if !trimmed.is_empty() {
                expect = (None, Vec::new());
            }
            continue;
        }
        let mut current: Option<Example> = None;
        for (m, line) in lines.by_ref() {
            if line.trim() == "```" {
                break;
            }
            if line.trim_start().starts_with("curl") {
                out.extend(current.take());
                current = Some(Example {
                    line: m + 1,
                    command: line.to_owned(),
                    status: expect.0,
                    contains: expect.1.clone(),
                });
            } else if let Some(c) = current.as_mut() {
                c.command.push('\n');
                c.command.push_str(line);
            }
        }
        out.extend(current);
        let _ = n;
        expect = (None, Vec::new());
    }
    out
}

/// Runs one example; returns its output and HTTP status.
fn run(example: &Example, base: &str) -> (String, u16) {
    // Under REASONABLE_TEST_TOKEN the server has a token; every example sends it.
    let token = crate::support::test_token()
        .map(|t| format!(" -H 'Authorization: Bearer {t}'"))
        .unwrap_or_default();
    let command = format!(
        "{}{token} --max-time 60 -w '\\nHTTP_STATUS=%{{http_code}}'",
        example.command.replace(DOC_BASE, base)
    );
    let output = Command::new("sh")
        .arg("-c")
        .arg(&command)
        .current_dir(repo())
        .output()
        .expect("sh and curl are installed");
    let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
    assert!(
        output.status.success(),
        "line {}: `{command}` failed: {}",
        example.line,
        String::from_utf8_lossy(&output.stderr)
    );
    let (body, status) = stdout
        .rsplit_once("\nHTTP_STATUS=")
        .unwrap_or((&stdout, "0"));
    (body.to_owned(), status.trim().parse().unwrap_or(0))
}

async fn run_all(file: &str, examples: Vec<Example>) {
    let server = TestServer::start().await;
    for example in examples {
        let base = server.base.clone();
        let ex = example.clone();
        let (body, status) = tokio::task::spawn_blocking(move || run(&ex, &base))
            .await
            .unwrap();
        let where_ = format!("{file}:{}", example.line);
        match example.status {
            Some(expected) => assert_eq!(status, expected, "{where_}: {body}"),
            None => assert!(
                (200..300).contains(&status),
                "{where_}: status {status}: {body}"
            ),
        }
        for needle in &example.contains {
            assert!(
                body.contains(needle.as_str()),
                "{where_}: no `{needle}` in:\n{body}"
            );
        }
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_curl_examples_of_the_docs_work() {
    if !crate::support::curl_and_sh("the curl examples of the docs") {
        return;
    }
    let text = std::fs::read_to_string(repo().join("docs/api.md")).unwrap();
    let found = examples(&text);
    assert!(
        found.len() >= 20,
        "docs/api.md has {} curl examples",
        found.len()
    );
    run_all("docs/api.md", found).await;
    // The README's examples, if it has any, against a server of their own.
    if let Ok(readme) = std::fs::read_to_string(repo().join("README.md")) {
        let found = examples(&readme);
        if !found.is_empty() {
            run_all("README.md", found).await;
        }
    }
}

#[test]
fn examples_are_extracted_with_their_expectations() {
    let md = "text\n<!-- expect 422; contains: a | \"b\":1 -->\n```sh\ncurl -s x \\\n  -d '{\n}'\ncurl y\n```\n\n```sh\ncurl z\n```\n";
    let found = examples(md);
    assert_eq!(found.len(), 3);
    assert_eq!(found[0].command, "curl -s x \\\n  -d '{\n}'");
    assert_eq!(
        (found[0].status, found[0].contains.clone()),
        (Some(422), vec!["a".to_owned(), "\"b\":1".to_owned()])
    );
    assert_eq!(
        (found[1].command.as_str(), found[1].status),
        ("curl y", Some(422))
    );
    assert_eq!(
        (found[2].command.as_str(), found[2].status),
        ("curl z", None)
    );
}
