//! Source files and the lexical pre-scan that runs before the grammar.
//!
//! The pre-scan guards the parser: it refuses files over [`MAX_SOURCE_BYTES`], nesting deeper
//! than [`MAX_NESTING`], unterminated strings and block comments, and it splits a file into
//! top-level `stakeholder` blocks so that a syntax error in one block does not hide the
//! errors in the others.

use reasonable_base::text::{Diagnostic, Severity, Source, line_col};

use crate::Compilation;

use crate::ast::Span;
use crate::diag;
use crate::words;

/// Largest accepted source file. Stakeholder files are a few kilobytes; anything near this
/// size is a mistake (a wrong file, generated garbage), and the limit keeps every later pass
/// cheap.
pub const MAX_SOURCE_BYTES: usize = 1 << 20;

/// Deepest accepted nesting of parentheses and `if`s within one expression.
pub const MAX_NESTING: usize = 64;

/// The size check alone, for callers that want to refuse a file before reading it.
pub fn check_source_size(name: &str, len: usize) -> Result<(), Box<Diagnostic>> {
    match size_error(name, len) {
        Some(d) => Err(Box::new(d)),
        None => Ok(()),
    }
}

/// A file that could not become a [`Source`]: why, and a lossy copy of its text so that the
/// diagnostic's caret can still be shown.
#[derive(Debug, Clone, PartialEq)]
pub struct RejectedSource {
    pub diagnostic: Diagnostic,
    pub lossy: Source,
}

/// A stakeholder file from its bytes: checks size and UTF-8. An invalid byte is reported at
/// its line and column (columns count the valid characters before it).
pub fn source_from_bytes(name: &str, bytes: &[u8]) -> Result<Source, Box<RejectedSource>> {
    let reject = |diagnostic: Diagnostic| {
        Box::new(RejectedSource {
            diagnostic,
            lossy: Source::new(name, String::from_utf8_lossy(bytes)),
        })
    };
    if let Some(d) = size_error(name, bytes.len()) {
        return Err(reject(d));
    }
    match std::str::from_utf8(bytes) {
        Ok(text) => Ok(Source::new(name, text)),
        Err(e) => {
            let valid = e.valid_up_to();
            // The prefix is valid by construction.
            let prefix = String::from_utf8_lossy(&bytes[..valid]);
            let (line, column) = line_col(&prefix, valid);
            let bad = bytes.get(valid).copied().unwrap_or(0);
            Err(reject(Diagnostic {
                severity: Severity::Error,
                code: "E0002".into(),
                message: "the file is not valid UTF-8".into(),
                file: name.to_string(),
                line,
                column,
                span: valid..valid + e.error_len().unwrap_or(1),
                label: format!("byte 0x{bad:02X} here is not part of a UTF-8 character"),
                hint: Some("save the file as UTF-8 text".into()),
            }))
        }
    }
}

/// Stakeholder files as received: those to compile, those refused before compiling (too
/// large, not UTF-8), and the paths that could not be read.
#[derive(Debug, Clone, Default)]
pub struct SourceFiles {
    pub sources: Vec<Source>,
    pub rejected: Vec<RejectedSource>,
    pub io_errors: Vec<String>,
}

impl SourceFiles {
    /// Adds a file from its bytes: a source, or a rejection with its diagnostic.
    pub fn add_bytes(&mut self, name: &str, bytes: &[u8]) {
        match source_from_bytes(name, bytes) {
            Ok(source) => self.sources.push(source),
            Err(rejected) => self.rejected.push(*rejected),
        }
    }

    /// No file at all (neither compiled nor refused).
    pub fn is_empty(&self) -> bool {
        self.sources.is_empty() && self.rejected.is_empty()
    }

    /// Every diagnostic of the refused files and of `compilation`, in that order.
    pub fn diagnostics<'a>(
        &'a self,
        compilation: &'a Compilation,
    ) -> impl Iterator<Item = &'a Diagnostic> {
        self.rejected
            .iter()
            .map(|r| &r.diagnostic)
            .chain(&compilation.diagnostics)
    }

    /// The texts diagnostics point into (the compiled files and the refused ones' copies).
    pub fn all_sources(&self) -> Vec<Source> {
        let mut all = self.sources.clone();
        all.extend(self.rejected.iter().map(|r| r.lossy.clone()));
        all
    }

    /// No file was refused or unreadable, and `compilation` has no error.
    pub fn is_ok(&self, compilation: &Compilation) -> bool {
        self.io_errors.is_empty() && self.rejected.is_empty() && !compilation.has_errors()
    }
}

pub(crate) fn size_error(name: &str, len: usize) -> Option<Diagnostic> {
    if len <= MAX_SOURCE_BYTES {
        return None;
    }
    Some(Diagnostic {
        severity: Severity::Error,
        code: "E0001".into(),
        message: format!(
            "the file is too large: {:.1} MiB, the limit is {} MiB",
            len as f64 / (1u64 << 20) as f64,
            MAX_SOURCE_BYTES >> 20
        ),
        file: name.to_string(),
        line: 1,
        column: 1,
        span: 0..0,
        label: "file starts here".into(),
        hint: Some("stakeholder files are small; is this the right file?".into()),
    })
}

/// A top-level piece of a file: one `stakeholder` block (or the text before the first).
#[derive(Debug, Clone)]
pub(crate) struct Chunk {
    pub(crate) span: Span,
    /// Where the block's `{` is, when it is never closed.
    pub unclosed_brace: Option<usize>,
}

#[derive(Debug)]
pub(crate) struct Prescan {
    pub chunks: Vec<Chunk>,
    /// True when the file holds nothing but whitespace and comments.
    pub blank: bool,
}

fn is_ident_char(b: u8) -> bool {
    b.is_ascii_alphanumeric() || b == b'_'
}

/// Scans the file once, byte by byte (no recursion). Returns fatal lexical errors, or the
/// chunks to parse.
pub(crate) fn prescan(file: &str, text: &str) -> Result<Prescan, Vec<Diagnostic>> {
    let bytes = text.as_bytes();
    let mut errors = Vec::new();
    let mut i = 0;
    let mut blank = true;
    // Open parentheses: the number of `if`s opened inside each, innermost last.
    let mut parens: Vec<(usize, usize)> = Vec::new();
    let mut top_ifs = 0usize;
    let mut brace_depth = 0usize;
    let mut block_brace: Option<usize> = None;
    let mut chunk_starts = vec![0usize];
    let mut unclosed: Vec<Option<usize>> = vec![None];
    let mut depth_reported = false;
    let err = |code: &str, at: usize, len: usize, msg: String| {
        diag::make(
            Severity::Error,
            code,
            file,
            text,
            Span::new(at, at + len),
            msg,
        )
    };
    while i < bytes.len() {
        let b = bytes[i];
        match b {
            b' ' | b'\t' | b'\r' | b'\n' => i += 1,
            b'/' if bytes.get(i + 1) == Some(&b'/') => {
                while i < bytes.len() && bytes[i] != b'\n' {
                    i += 1;
                }
            }
            b'/' if bytes.get(i + 1) == Some(&b'*') => {
                let start = i;
                match text[i + 2..].find("*/") {
                    Some(end) => i = i + 2 + end + 2,
                    None => {
                        let mut d = err(
                            "E0006",
                            start,
                            2,
                            "this block comment is never closed".into(),
                        );
                        d.label = "comment starts here".into();
                        d.hint = Some("close it with `*/`".into());
                        errors.push(d);
                        i = bytes.len();
                    }
                }
            }
            b'"' => {
                blank = false;
                let start = i;
                i += 1;
                let mut closed = false;
                while i < bytes.len() {
                    match bytes[i] {
                        b'\\' => i += 2,
                        b'"' => {
                            i += 1;
                            closed = true;
                            break;
                        }
                        b'\n' => break,
                        _ => i += 1,
                    }
                }
                if !closed {
                    let mut d = err("E0007", start, 1, "this string is never closed".into());
                    d.label = "string starts here".into();
                    d.hint = Some(
                        "close it with `\"` on the same line; long texts can be written as \
                         several strings in a row"
                            .into(),
                    );
                    errors.push(d);
                }
            }
            b'(' => {
                blank = false;
                parens.push((i, 0));
                let depth = parens.len() + top_ifs + parens.iter().map(|p| p.1).sum::<usize>();
                if depth > MAX_NESTING && !depth_reported {
                    depth_reported = true;
                    let mut d = err(
                        "E0003",
                        i,
                        1,
                        format!("expression nested too deeply (more than {MAX_NESTING} levels)"),
                    );
                    d.label = format!("level {} starts here", MAX_NESTING + 1);
                    d.hint = Some("split the expression into several `let`s".into());
                    errors.push(d);
                }
                i += 1;
            }
            b')' => {
                blank = false;
                parens.pop();
                i += 1;
            }
            b',' => {
                // A new argument: the `if`s of the previous one are finished.
                blank = false;
                if let Some(top) = parens.last_mut() {
                    top.1 = 0;
                }
                i += 1;
            }
            b'{' => {
                blank = false;
                if brace_depth == 0 {
                    block_brace = Some(i);
                }
                brace_depth += 1;
                i += 1;
            }
            b'}' => {
                blank = false;
                brace_depth = brace_depth.saturating_sub(1);
                if brace_depth == 0 {
                    block_brace = None;
                }
                parens.clear();
                top_ifs = 0;
                i += 1;
            }
            c if c.is_ascii_alphabetic() || c == b'_' => {
                let first_token = blank;
                blank = false;
                let start = i;
                while i < bytes.len() && is_ident_char(bytes[i]) {
                    i += 1;
                }
                let word = &text[start..i];
                if word == "if" {
                    match parens.last_mut() {
                        Some(top) => top.1 += 1,
                        None => top_ifs += 1,
                    }
                    let depth = parens.len() + top_ifs + parens.iter().map(|p| p.1).sum::<usize>();
                    if depth > MAX_NESTING && !depth_reported {
                        depth_reported = true;
                        let mut d = err(
                            "E0003",
                            start,
                            2,
                            format!(
                                "expression nested too deeply (more than {MAX_NESTING} levels)"
                            ),
                        );
                        d.label = format!("level {} starts here", MAX_NESTING + 1);
                        d.hint = Some("split the expression into several `let`s".into());
                        errors.push(d);
                    }
                } else if words::STATEMENT_KEYWORDS.contains(&word) {
                    parens.clear();
                    top_ifs = 0;
                    if word == "stakeholder" && brace_depth == 0 {
                        // The first block also takes the comments before it.
                        if !first_token && chunk_starts.last() != Some(&start) {
                            chunk_starts.push(start);
                            unclosed.push(None);
                        }
                    }
                }
            }
            _ => {
                blank = false;
                // Skip one whole character.
                let len = text[i..].chars().next().map_or(1, char::len_utf8);
                i += len;
            }
        }
    }
    // Only the last block can be unclosed: after an unclosed `{`, every later `stakeholder`
    // is inside it and so in the same chunk.
    if brace_depth > 0
        && let Some(last) = unclosed.last_mut()
    {
        *last = block_brace;
    }
    if !errors.is_empty() {
        return Err(errors);
    }
    let mut chunks = Vec::new();
    for (k, &start) in chunk_starts.iter().enumerate() {
        let end = chunk_starts.get(k + 1).copied().unwrap_or(text.len());
        chunks.push(Chunk {
            span: Span::new(start, end),
            unclosed_brace: unclosed.get(k).copied().flatten(),
        });
    }
    Ok(Prescan { chunks, blank })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn invalid_utf8_reports_line_and_column_of_first_bad_byte() {
        let bytes = b"// ok\nstakeholder \xFFx";
        let d = source_from_bytes("f.reasons", bytes)
            .expect_err("must fail")
            .diagnostic;
        assert_eq!((d.line, d.column), (2, 13));
        assert_eq!(d.code, "E0002");
    }

    #[test]
    fn oversize_is_refused() {
        let big = vec![b' '; MAX_SOURCE_BYTES + 1];
        let d = source_from_bytes("big", &big)
            .expect_err("must fail")
            .diagnostic;
        assert_eq!(d.code, "E0001");
    }

    #[test]
    fn deep_parentheses_stop_at_the_limit() {
        let text = format!("{}1{}", "(".repeat(10_000), ")".repeat(10_000));
        let errs = prescan("f", &text).expect_err("too deep");
        assert_eq!(errs.len(), 1);
        assert_eq!(errs[0].code, "E0003");
        assert_eq!(errs[0].column, MAX_NESTING + 1);
    }

    #[test]
    fn else_if_chains_count_as_nesting() {
        let mut text = String::from("let x = ");
        for _ in 0..(MAX_NESTING + 1) {
            text.push_str("if a then 1 else ");
        }
        text.push('0');
        assert!(prescan("f", &text).is_err());
        let ok = "let x = if a then 1 else if b then 2 else 3\nlet y = if c then 1 else 2";
        assert!(prescan("f", ok).is_ok());
    }

    #[test]
    fn splits_top_level_blocks() {
        let text = "// c\nstakeholder a \"A\" { }\nstakeholder b \"B\" { let x = \"{\" }\n";
        let p = prescan("f", text).expect("ok");
        assert_eq!(p.chunks.len(), 2);
        assert!(text[p.chunks[1].span.start..].starts_with("stakeholder b"));
        assert!(p.chunks.iter().all(|c| c.unclosed_brace.is_none()));
    }

    #[test]
    fn remembers_an_unclosed_block() {
        let text = "stakeholder a \"A\" {\n param x = 1\n";
        let p = prescan("f", text).expect("ok");
        assert_eq!(p.chunks[0].unclosed_brace, Some(18));
    }

    #[test]
    fn unterminated_string_and_comment() {
        assert_eq!(
            prescan("f", "description \"abc\n").expect_err("e")[0].code,
            "E0007"
        );
        assert_eq!(prescan("f", "/* abc").expect_err("e")[0].code, "E0006");
        assert!(prescan("f", "  // only a comment\n").expect("ok").blank);
    }
}
