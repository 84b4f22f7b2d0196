//! Every ```reasons block in docs/dsl.md and docs/stakeholders.md compiles as documented:
//! plain blocks with no diagnostic at all, `reasons,warns` with warnings but no error,
//! `reasons,fails` with at least one error; `reasons,file=PATH` must also equal that file.

use std::path::Path;

use reasonable_base::text::Source;
use reasonable_dsl::{Vocabulary, compile};

struct Block {
    doc: String,
    line: usize,
    info: String,
    text: String,
}

fn blocks(doc: &str) -> Vec<Block> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(doc);
    let md = std::fs::read_to_string(&path).expect("doc present");
    let mut out = Vec::new();
    let mut current: Option<Block> = None;
    for (i, line) in md.lines().enumerate() {
        match current.take() {
            None => {
                if let Some(info) = line.strip_prefix("```")
                    && info.starts_with("reasons")
                {
                    current = Some(Block {
                        doc: doc.to_string(),
                        line: i + 1,
                        info: info.trim().to_string(),
                        text: String::new(),
                    });
                }
            }
            Some(mut b) => {
                if line.starts_with("```") {
                    out.push(b);
                } else {
                    b.text.push_str(line);
                    b.text.push('\n');
                    current = Some(b);
                }
            }
        }
    }
    assert!(current.is_none(), "{doc}: unclosed code block");
    out
}

fn check_doc(doc: &str, min_blocks: usize) {
    let vocab = Vocabulary::standard();
    let all = blocks(doc);
    assert!(
        all.len() >= min_blocks,
        "{doc}: only {} reasons blocks",
        all.len()
    );
    let mut failures = Vec::new();
    for b in &all {
        let name = format!("{}:{}", b.doc, b.line);
        let src = Source::new(name.clone(), b.text.clone());
        let c = compile(std::slice::from_ref(&src), &vocab);
        let rendered = c.render(std::slice::from_ref(&src));
        let mut flags = b.info.split(',').skip(1);
        let flag = flags.next().unwrap_or("");
        match flag {
            "" => {
                if !c.diagnostics.is_empty() {
                    failures.push(format!("{name}: expected a clean compile\n{rendered}"));
                }
            }
            "warns" => {
                if c.has_errors() || c.warning_count() == 0 {
                    failures.push(format!("{name}: expected warnings only\n{rendered}"));
                }
            }
            "fails" => {
                if !c.has_errors() {
                    failures.push(format!("{name}: marked `fails` but compiles"));
                }
            }
            f if f.starts_with("file=") => {
                let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(&f["file=".len()..]);
                let file = std::fs::read_to_string(&path).expect("quoted file present");
                if file != b.text {
                    failures.push(format!("{name}: differs from {}", path.display()));
                }
                if !c.diagnostics.is_empty() {
                    failures.push(format!("{name}: expected a clean compile\n{rendered}"));
                }
            }
            other => failures.push(format!("{name}: unknown block flag `{other}`")),
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

#[test]
fn dsl_reference_examples_compile_as_marked() {
    check_doc("docs/dsl.md", 15);
}

#[test]
fn stakeholder_docs_quote_the_files_exactly() {
    check_doc("docs/stakeholders.md", 3);
}
