//! The syntax tree of a `.reasons` file, as written: names are still strings, units are still
//! text. Produced by `parser`, consumed by `check`. Spans are byte ranges into the file.
//!
//! Operator chains (`a + b - c`, `a and b and c`) are stored flat, and runs of prefix
//! operators (`not not x`, `- - x`) as counts, so the tree is only as deep as the file's
//! parentheses, calls and `if`s, which the parser bounds.

/// A byte range in one source file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(crate) struct Span {
    pub start: usize,
    pub end: usize,
}

impl Span {
    pub(crate) fn new(start: usize, end: usize) -> Self {
        Span { start, end }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Ident {
    pub name: String,
    pub span: Span,
}

/// A string literal (or several adjacent ones, concatenated), escapes resolved.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Text {
    pub value: String,
    pub span: Span,
    /// For each byte of `value` (and one past the end), its byte offset in the source, so
    /// errors inside a template can point at the right column.
    pub offsets: Vec<usize>,
}

impl Text {
    /// The source span of `value[start..end]`.
    pub(crate) fn sub_span(&self, start: usize, end: usize) -> Span {
        let at = |i: usize| self.offsets.get(i).copied().unwrap_or(self.span.end);
        let s = at(start);
        // The end maps to just past the last byte included.
        let e = if end > start { at(end - 1) + 1 } else { s };
        Span::new(s, e.max(s))
    }
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) struct File {
    pub stakeholders: Vec<StakeholderDecl>,
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) struct StakeholderDecl {
    pub name: Ident,
    pub title: Text,
    /// `for each <kind>`: the agents it is bound to, one instance each.
    pub binding: Option<Ident>,
    pub items: Vec<Item>,
    /// `stakeholder name "title"`, for diagnostics about the whole block.
    pub header_span: Span,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AccumulatorKind {
    /// `timer`: cumulative time while the condition holds; never resets.
    Cumulative,
    /// `streak`: time since the condition last started holding; 0 while it does not hold.
    Resetting,
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Item {
    Description(Text),
    Threshold {
        value: f64,
        span: Span,
    },
    Param {
        name: Ident,
        value: Expr,
    },
    Let {
        name: Ident,
        value: Expr,
    },
    Accumulator {
        kind: AccumulatorKind,
        name: Ident,
        condition: Expr,
    },
    Reason {
        name: Ident,
        title: Text,
        value: Expr,
        explain: Option<Text>,
    },
    Score {
        group: ScoreGroup,
        span: Span,
    },
}

/// `rule(arg, arg, ...)` in a score line, at the top or nested.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ScoreGroup {
    pub rule: Ident,
    pub args: Vec<ScoreArg>,
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ScoreArg {
    pub part: ScorePart,
    pub weight: Option<(f64, Span)>,
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) enum ScorePart {
    Term(Ident),
    Group(ScoreGroup),
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Expr {
    pub kind: ExprKind,
    pub span: Span,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ArithOp {
    Add,
    Sub,
    Mul,
    Div,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum CmpOp {
    Lt,
    Le,
    Gt,
    Ge,
    Eq,
    Ne,
}

impl CmpOp {
    pub(crate) fn symbol(self) -> &'static str {
        match self {
            CmpOp::Lt => "<",
            CmpOp::Le => "<=",
            CmpOp::Gt => ">",
            CmpOp::Ge => ">=",
            CmpOp::Eq => "==",
            CmpOp::Ne => "!=",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum LogicOp {
    And,
    Or,
}

/// A unit as written after a number, e.g. `km/h`; resolved by the checker.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct UnitText {
    pub text: String,
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Arg {
    pub name: Option<Ident>,
    pub value: Expr,
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) enum ExprKind {
    Number {
        value: f64,
        unit: Option<UnitText>,
    },
    Bool(bool),
    Name(String),
    Call {
        func: Ident,
        args: Vec<Arg>,
    },
    /// `count` unary minus signs in front of `operand`.
    Neg {
        count: usize,
        operand: Box<Expr>,
    },
    /// `count` `not`s in front of `operand`.
    Not {
        count: usize,
        operand: Box<Expr>,
    },
    /// `first op1 e1 op2 e2 ...`, all operators of one precedence level, left to right.
    Arith {
        first: Box<Expr>,
        rest: Vec<(ArithOp, Span, Expr)>,
    },
    Compare {
        op: CmpOp,
        op_span: Span,
        lhs: Box<Expr>,
        rhs: Box<Expr>,
    },
    Logic {
        op: LogicOp,
        operands: Vec<Expr>,
    },
    If {
        cond: Box<Expr>,
        then: Box<Expr>,
        otherwise: Box<Expr>,
    },
    /// Parentheses, kept only for their span.
    Paren(Box<Expr>),
}
