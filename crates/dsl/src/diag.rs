//! Building the language's diagnostics: a sink per file that turns spans into located
//! [`Diagnostic`]s (the type itself is shared with the scenario files, in the base crate).

use reasonable_base::text::{Diagnostic, Severity};

use crate::ast::Span;

/// Builds diagnostics for one file; keeps the file's name and text for positions.
#[derive(Debug)]
pub(crate) struct DiagSink<'a> {
    pub(crate) file: &'a str,
    pub(crate) text: &'a str,
    pub(crate) out: Vec<Diagnostic>,
}

impl<'a> DiagSink<'a> {
    pub(crate) fn new(file: &'a str, text: &'a str) -> Self {
        DiagSink {
            file,
            text,
            out: Vec::new(),
        }
    }

    pub(crate) fn error(
        &mut self,
        code: &str,
        span: Span,
        message: impl Into<String>,
    ) -> DiagBuilder<'_> {
        self.push(Severity::Error, code, span, message.into())
    }

    pub(crate) fn warning(
        &mut self,
        code: &str,
        span: Span,
        message: impl Into<String>,
    ) -> DiagBuilder<'_> {
        self.push(Severity::Warning, code, span, message.into())
    }

    fn push(
        &mut self,
        severity: Severity,
        code: &str,
        span: Span,
        message: String,
    ) -> DiagBuilder<'_> {
        let d = make(severity, code, self.file, self.text, span, message);
        self.out.push(d);
        let last = self.out.len() - 1;
        DiagBuilder {
            diag: &mut self.out[last],
        }
    }

    pub(crate) fn has_errors(&self) -> bool {
        self.out.iter().any(Diagnostic::is_error)
    }
}

/// Builds one diagnostic outside a sink.
pub(crate) fn make(
    severity: Severity,
    code: &str,
    file: &str,
    text: &str,
    span: Span,
    message: String,
) -> Diagnostic {
    Diagnostic::at(severity, code, file, text, span.start..span.end, message)
}

/// Adds a label and a hint to a diagnostic just pushed.
#[derive(Debug)]
pub(crate) struct DiagBuilder<'a> {
    diag: &'a mut Diagnostic,
}

impl DiagBuilder<'_> {
    pub(crate) fn label(self, label: impl Into<String>) -> Self {
        self.diag.label = label.into();
        self
    }

    pub(crate) fn hint(self, hint: impl Into<String>) -> Self {
        self.diag.hint = Some(hint.into());
        self
    }

    pub(crate) fn maybe_hint(self, hint: Option<String>) -> Self {
        if hint.is_some() {
            self.diag.hint = hint;
        }
        self
    }
}
