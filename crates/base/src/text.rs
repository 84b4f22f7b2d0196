//! Source text and diagnostics: a named file's text, and errors and warnings about places
//! in it, rendered like a compiler's (file:line:column, the line, a caret, a hint). Shared by
//! the stakeholder language and the scenario files, so both report problems alike.

use std::fmt::Write as _;
use std::ops::Range;

/// One input file: a name shown in diagnostics (usually its path) and its text.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Source {
    pub name: String,
    pub text: String,
}

impl Source {
    pub fn new(name: impl Into<String>, text: impl Into<String>) -> Self {
        Source {
            name: name.into(),
            text: text.into(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Severity {
    Error,
    Warning,
}

impl Severity {
    pub fn as_str(self) -> &'static str {
        match self {
            Severity::Error => "error",
            Severity::Warning => "warning",
        }
    }
}

/// One finding about one place in one file. Line and column are 1-based; the column counts
/// characters (not bytes) from the start of the line; `span` is the byte range in the file.
#[derive(Debug, Clone, PartialEq)]
pub struct Diagnostic {
    pub severity: Severity,
    /// Stable code, e.g. `E0201`; the list is in docs/dsl.md.
    pub code: String,
    /// What is wrong, in plain words.
    pub message: String,
    /// The source name, as given in [`Source::name`].
    pub file: String,
    pub line: usize,
    pub column: usize,
    pub span: Range<usize>,
    /// A short note printed under the caret.
    pub label: String,
    /// A suggestion ("did you mean `x`?") or an explanation of how to fix it.
    pub hint: Option<String>,
}

impl Diagnostic {
    /// A diagnostic about `span` (bytes) of `text`, the file named `file`; its line and
    /// column are computed from the text. No label or hint yet.
    pub fn at(
        severity: Severity,
        code: &str,
        file: &str,
        text: &str,
        span: Range<usize>,
        message: impl Into<String>,
    ) -> Diagnostic {
        let (line, column) = line_col(text, span.start);
        Diagnostic {
            severity,
            code: code.to_owned(),
            message: message.into(),
            file: file.to_owned(),
            line,
            column,
            span: span.start..span.end.max(span.start),
            label: String::new(),
            hint: None,
        }
    }

    pub fn is_error(&self) -> bool {
        self.severity == Severity::Error
    }

    /// Rustc-like rendering: header, `--> file:line:col`, the source line and a caret under
    /// the span (only its first line when it spans several), then the hint. When `sources`
    /// does not hold the file, only the header, location and hint are printed.
    pub fn render(&self, sources: &[Source]) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "{}[{}]: {}",
            self.severity.as_str(),
            self.code,
            self.message
        );
        let snippet = sources
            .iter()
            .find(|s| s.name == self.file)
            .and_then(|s| line_text(&s.text, self.line));
        let gutter = self.line.to_string().len();
        let pad = " ".repeat(gutter);
        let _ = writeln!(out, "{pad}--> {}:{}:{}", self.file, self.line, self.column);
        if let Some(line) = snippet {
            // Tabs are shown as four spaces; the caret is placed in the same expanded columns.
            let shown: String = line.replace('\t', "    ");
            let col0 = self.column.saturating_sub(1);
            let prefix: String = line.chars().take(col0).collect();
            let caret_start = display_width(&prefix);
            let span_len = self.span.end.saturating_sub(self.span.start);
            let span_in_line: String = {
                let rest: String = line.chars().skip(col0).collect();
                let mut taken = String::new();
                let mut bytes = 0;
                for c in rest.chars() {
                    if bytes >= span_len {
                        break;
                    }
                    bytes += c.len_utf8();
                    taken.push(c);
                }
                taken
            };
            let caret_len = display_width(&span_in_line).max(1);
            let _ = writeln!(out, "{pad} |");
            let _ = writeln!(out, "{:>gutter$} | {}", self.line, shown.trim_end());
            let _ = write!(
                out,
                "{pad} | {}{}",
                " ".repeat(caret_start),
                "^".repeat(caret_len)
            );
            if self.label.is_empty() {
                out.push('\n');
            } else {
                let _ = writeln!(out, " {}", self.label);
            }
        }
        if let Some(hint) = &self.hint {
            let _ = writeln!(out, "{pad} |");
            for (i, line) in hint.lines().enumerate() {
                if i == 0 {
                    let _ = writeln!(out, "{pad} = help: {line}");
                } else {
                    let _ = writeln!(out, "{pad}         {line}");
                }
            }
        }
        out
    }
}

/// Every diagnostic rendered, separated by blank lines.
pub fn render_all(diagnostics: &[Diagnostic], sources: &[Source]) -> String {
    let mut out = String::new();
    for (i, d) in diagnostics.iter().enumerate() {
        if i > 0 {
            out.push('\n');
        }
        out.push_str(&d.render(sources));
    }
    out
}

fn display_width(s: &str) -> usize {
    s.chars().map(|c| if c == '\t' { 4 } else { 1 }).sum()
}

fn line_text(text: &str, line: usize) -> Option<&str> {
    text.split('\n')
        .nth(line.checked_sub(1)?)
        .map(|l| l.trim_end_matches('\r'))
}

/// 1-based line and character column of a byte offset (clamped to the text, and moved back to
/// a character boundary).
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let mut offset = offset.min(text.len());
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &text[..offset];
    let line = before.bytes().filter(|&b| b == b'\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = before[line_start..].chars().count() + 1;
    (line, column)
}

/// The closest candidate to `name`, if it is close enough to be a plausible typo.
pub fn did_you_mean<'a, I>(name: &str, candidates: I) -> Option<String>
where
    I: IntoIterator<Item = &'a str>,
{
    let lower = name.to_lowercase();
    let mut best: Option<(usize, f64, &str)> = None;
    for cand in candidates {
        if cand == name {
            continue;
        }
        let dist = strsim::damerau_levenshtein(&lower, &cand.to_lowercase());
        let sim = strsim::jaro_winkler(&lower, &cand.to_lowercase());
        let max_len = lower.chars().count().max(cand.chars().count());
        let close = dist <= (max_len / 3).max(1) || sim >= 0.88;
        if !close {
            continue;
        }
        let better = match best {
            None => true,
            Some((bd, bs, bc)) => {
                dist < bd || (dist == bd && (sim > bs || (sim == bs && cand < bc)))
            }
        };
        if better {
            best = Some((dist, sim, cand));
        }
    }
    best.map(|(_, _, c)| format!("did you mean `{c}`?"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_col_counts_chars_not_bytes() {
        let text = "ab\nµµx\n";
        // 'x' is at byte 3 + 4 = 7.
        assert_eq!(line_col(text, 7), (2, 3));
        assert_eq!(line_col(text, 0), (1, 1));
        // Inside a multi-byte char: moved back to its start.
        assert_eq!(line_col(text, 4), (2, 1));
        // Past the end: clamped.
        assert_eq!(line_col(text, 999), (3, 1));
    }

    #[test]
    fn render_puts_caret_under_span() {
        let src = Source::new("a.reasons", "let x = foo + 1\n");
        let d = Diagnostic {
            severity: Severity::Error,
            code: "E0201".into(),
            message: "unknown name `foo`".into(),
            file: "a.reasons".into(),
            line: 1,
            column: 9,
            span: 8..11,
            label: "not defined".into(),
            hint: Some("did you mean `fox`?".into()),
        };
        let r = d.render(std::slice::from_ref(&src));
        let expected = "error[E0201]: unknown name `foo`\n \
                        --> a.reasons:1:9\n  \
                        |\n\
                        1 | let x = foo + 1\n  \
                        |         ^^^ not defined\n  \
                        |\n  \
                        = help: did you mean `fox`?\n";
        assert_eq!(r, expected);
    }

    #[test]
    fn suggestions_only_for_close_names() {
        let cands = ["vru_distance", "vru_speed", "ego_speed"];
        assert_eq!(
            did_you_mean("vru_distnce", cands).as_deref(),
            Some("did you mean `vru_distance`?")
        );
        assert_eq!(did_you_mean("zzz", cands), None);
    }
}
