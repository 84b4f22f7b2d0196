//! Text to AST. The only module that knows pest: its pairs and errors are turned into
//! [`ast`](super::ast) nodes and [`Diagnostic`](reasonable_base::text::Diagnostic)s here and go no further.
//!
//! A file is first pre-scanned ([`source::prescan`]), then each top-level `stakeholder` block
//! is parsed on its own, so one syntax error per block is reported and the blocks that parse
//! still reach the checker.

use pest::Parser as _;
use pest::error::{ErrorVariant, InputLocation};
use pest::iterators::Pair;

use crate::ast::*;
use crate::diag::DiagSink;
use crate::source::{self, Chunk};
use crate::words;

#[derive(pest_derive::Parser)]
#[grammar = "../../grammar/reasons.pest"]
struct ReasonsParser;

/// Parses one file. Returns the stakeholder blocks that parsed; errors go to `sink`.
pub(crate) fn parse_file(sink: &mut DiagSink<'_>) -> File {
    let text = sink.text;
    let mut file = File {
        stakeholders: Vec::new(),
    };
    let scan = match source::prescan(sink.file, text) {
        Ok(scan) => scan,
        Err(errors) => {
            sink.out.extend(errors);
            return file;
        }
    };
    if scan.blank {
        return file;
    }
    for chunk in &scan.chunks {
        let chunk_text = &text[chunk.span.start..chunk.span.end];
        match ReasonsParser::parse(Rule::file, chunk_text) {
            Ok(mut pairs) => {
                let Some(root) = pairs.next() else { continue };
                let mut b = Builder {
                    offset: chunk.span.start,
                    sink: &mut *sink,
                };
                for p in root.into_inner() {
                    if p.as_rule() == Rule::stakeholder {
                        file.stakeholders.push(b.stakeholder(p));
                    }
                }
            }
            Err(e) => syntax_error(sink, chunk, chunk_text, e),
        }
    }
    file
}

/// Plain-words name of what a rule stands for, in an "expected ..." list.
fn human(rule: Rule) -> Option<&'static str> {
    use Rule::*;
    Some(match rule {
        EOI => "end of file",
        stakeholder | kw_stakeholder => "`stakeholder`",
        description | kw_description => "`description`",
        threshold | kw_threshold => "`threshold`",
        param | kw_param => "`param`",
        let_decl | kw_let => "`let`",
        timer | kw_timer => "`timer`",
        streak | kw_streak => "`streak`",
        reason | kw_reason => "`reason`",
        score | kw_score => "`score`",
        explain | kw_explain => "`explain`",
        kw_while => "`while`",
        binding | kw_for => "`for each`",
        kw_each => "`each`",
        kw_if => "`if`",
        kw_then => "`then`",
        kw_else => "`else`",
        kw_and => "`and`",
        kw_or => "`or`",
        kw_not => "`not`",
        kw_true | kw_false | boolean => "`true` or `false`",
        ident | name | arg_name => "a name",
        score_arg | score_rule => "a term name",
        number | signed_number => "a number",
        text | string | string_inner => "a string in double quotes",
        expr | if_expr | or_expr | and_expr | not_expr | cmp_expr | sum | product | unary
        | quantity | call | paren | arg | op_neg => "an expression",
        unit | unit_inv | unit_div | unit_known | unit_word | unit_exp => "a unit",
        lbrace => "`{`",
        rbrace => "`}`",
        lparen => "`(`",
        rparen => "`)`",
        comma => "`,`",
        colon => "`:`",
        assign => "`=`",
        op_le | op_ge | op_eq | op_ne | op_lt | op_gt => "a comparison",
        op_add | op_sub | op_mul | op_div => "an operator",
        _ => return None,
    })
}

fn join_expected(names: &[&str]) -> String {
    match names {
        [] => "something else".to_string(),
        [one] => (*one).to_string(),
        [init @ .., last] => format!("{} or {last}", init.join(", ")),
    }
}

/// What is at `pos`: a word, a number, an operator, or the end of the file.
fn found_token(text: &str, pos: usize) -> (String, usize) {
    let rest = &text[pos.min(text.len())..];
    let Some(c) = rest.chars().next() else {
        return ("end of file".to_string(), 0);
    };
    let len = if c.is_ascii_alphanumeric() || c == '_' {
        rest.find(|ch: char| !(ch.is_ascii_alphanumeric() || ch == '_' || ch == '.'))
            .unwrap_or(rest.len())
    } else if rest.starts_with("&&") || rest.starts_with("||") || rest.starts_with("==") {
        2
    } else {
        c.len_utf8()
    };
    (format!("`{}`", &rest[..len]), len)
}

fn syntax_error(
    sink: &mut DiagSink<'_>,
    chunk: &Chunk,
    chunk_text: &str,
    e: pest::error::Error<Rule>,
) {
    let pos = match e.location {
        InputLocation::Pos(p) => p,
        InputLocation::Span((s, _)) => s,
    };
    let (found, len) = found_token(chunk_text, pos);
    let at = chunk.span.start + pos;
    let span = Span::new(at, at + len);
    let (message, label) = match &e.variant {
        ErrorVariant::ParsingError { positives, .. } => {
            let mut names: Vec<&str> = Vec::new();
            for r in positives {
                if let Some(h) = human(*r)
                    && !names.contains(&h)
                {
                    names.push(h);
                }
            }
            // Every item keyword (human() writes them in backticks): say "a declaration".
            let is_item = |n: &str| words::ITEM_KEYWORDS.contains(&n.trim_matches('`'));
            if words::ITEM_KEYWORDS
                .iter()
                .all(|w| names.iter().any(|n| n.trim_matches('`') == *w))
            {
                names.retain(|n| !is_item(n));
                names.insert(
                    0,
                    "a declaration (`param`, `let`, `timer`, `reason`, `score`, ...)",
                );
            }
            // An expression can always be continued by an operator; saying so first buries
            // the useful alternatives, so operators go last.
            names.sort_by_key(|n| matches!(*n, "an operator" | "a comparison" | "a unit"));
            let list = join_expected(&names);
            let is_cmp = matches!(
                found.as_str(),
                "`<`" | "`>`" | "`<=`" | "`>=`" | "`==`" | "`!=`"
            );
            if is_cmp && !names.contains(&"a comparison") {
                (
                    "syntax error: comparisons cannot be chained".to_string(),
                    "a second comparison".to_string(),
                )
            } else {
                (
                    format!("syntax error: expected {list}, found {found}"),
                    format!("expected {list}"),
                )
            }
        }
        ErrorVariant::CustomError { message } => (
            format!("syntax error: {message}"),
            "the parser stopped here".to_string(),
        ),
    };
    let hint = syntax_hint(sink.text, chunk, at, &found, &label);
    sink.error("E0004", span, message)
        .label(label)
        .maybe_hint(hint);
}

fn syntax_hint(
    text: &str,
    chunk: &Chunk,
    at: usize,
    found: &str,
    expected: &str,
) -> Option<String> {
    if let Some(brace) = chunk.unclosed_brace
        && (found == "`stakeholder`" || found == "end of file")
    {
        let (l, c) = reasonable_base::text::line_col(text, brace);
        return Some(format!(
            "the block opened with `{{` at {l}:{c} is never closed; add `}}` at its end"
        ));
    }
    let word = found.trim_matches('`');
    if found == "`=`"
        && let Some(named) = named_with_equals(text, at)
    {
        let line = text[..at].rsplit('\n').next().unwrap_or("");
        let what = if line.trim_start().starts_with("score") {
            "a weight is written with a colon"
        } else {
            "named arguments take a colon"
        };
        return Some(format!("{what}: write `{named}`"));
    }
    if is_keyword(word) && expected.contains("a name") {
        return Some(format!(
            "`{word}` is a keyword and cannot be used as a name"
        ));
    }
    Some(
        match found {
            "`&&`" | "`&`" => "write `and` for a logical and",
            "`||`" | "`|`" => "write `or` for a logical or",
            "`!`" => "write `not` to negate a condition",
            "`<`" | "`>`" | "`<=`" | "`>=`" | "`==`" | "`!=`" => {
                "to test a range write `a < b and b < c`"
            }
            "`=`" if expected.contains("a comparison") => "to compare two values write `==`",
            "`if`" => "an `if` inside an operation needs parentheses: `1 + (if c then a else b)`",
            "`{`" if text[..at].trim_end().ends_with(')') => {
                "write `if cond then a else b`; blocks in braces are only for stakeholders"
            }
            _ => {
                let before = text[..at].trim_end();
                let prev_word = before
                    .rsplit(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
                    .next()
                    .unwrap_or("");
                let kw_before = before[..before.len() - prev_word.len()]
                    .trim_end()
                    .rsplit(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
                    .next()
                    .unwrap_or("");
                if expected == "expected a string in double quotes" {
                    match kw_before {
                        "reason" => {
                            return Some(format!(
                                "a term needs a title in quotes: `reason {prev_word} \"what it \
                                 measures\" = ...`"
                            ));
                        }
                        "stakeholder" => {
                            return Some(format!(
                                "a stakeholder needs a title in quotes: `stakeholder \
                                 {prev_word} \"the driver\" {{ ... }}`"
                            ));
                        }
                        _ => {}
                    }
                }
                if expected.contains("`:`") && matches!(prev_word, "above" | "below" | "rate") {
                    return Some(format!(
                        "named arguments take a colon: `{prev_word}: ...`, e.g. \
                         `decay(vru_distance, below: 8 m, rate: 0.2 /m)`"
                    ));
                }
                if expected == "expected a number" && before.ends_with("threshold") {
                    return Some(
                        "give the threshold a value in [0, 1], e.g. `threshold 0.7`; without a \
                         `threshold` line it is 0.7"
                            .to_string(),
                    );
                }
                return None;
            }
        }
        .to_string(),
    )
}

/// `below: 8 m` when the `=` at `at` follows a lone name that opens an argument, as in
/// `decay(x, below=8 m, ...)` or `mean(a=2, ...)`: what it should have been.
fn named_with_equals(text: &str, at: usize) -> Option<String> {
    let before = text[..at].trim_end();
    let name_len = before
        .chars()
        .rev()
        .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
        .count();
    let (head, name) = before.split_at(before.len() - name_len);
    if name.is_empty() || !(head.trim_end().ends_with('(') || head.trim_end().ends_with(',')) {
        return None;
    }
    // The value: up to the `,` or `)` that ends this argument.
    let rest = &text[at + 1..];
    let mut depth = 0usize;
    let mut end = rest.len();
    for (i, c) in rest.char_indices() {
        match c {
            '(' => depth += 1,
            ')' if depth == 0 => {
                end = i;
                break;
            }
            ')' => depth -= 1,
            ',' | '\n' if depth == 0 => {
                end = i;
                break;
            }
            _ => {}
        }
    }
    let value = rest[..end].trim();
    let value = if value.is_empty() { "..." } else { value };
    Some(format!("{name}: {value}"))
}

fn is_keyword(word: &str) -> bool {
    words::KEYWORDS.contains(&word)
}

/// Turns pairs of one chunk into AST nodes; spans are shifted to file offsets.
struct Builder<'s, 'a> {
    offset: usize,
    sink: &'s mut DiagSink<'a>,
}

impl Builder<'_, '_> {
    fn span(&self, p: &Pair<'_, Rule>) -> Span {
        let s = p.as_span();
        Span::new(self.offset + s.start(), self.offset + s.end())
    }

    fn ident(&self, p: Pair<'_, Rule>) -> Ident {
        Ident {
            name: p.as_str().to_string(),
            span: self.span(&p),
        }
    }

    fn stakeholder(&mut self, p: Pair<'_, Rule>) -> StakeholderDecl {
        let mut name = None;
        let mut title = None;
        let mut binding = None;
        let mut items = Vec::new();
        let mut header_start = self.span(&p).start;
        let mut header_end = header_start;
        for c in p.into_inner() {
            match c.as_rule() {
                Rule::kw_stakeholder => header_start = self.span(&c).start,
                Rule::ident => name = Some(self.ident(c)),
                Rule::text => {
                    let t = self.text(c);
                    header_end = t.span.end;
                    title = Some(t);
                }
                Rule::binding => {
                    header_end = self.span(&c).end;
                    binding = c
                        .into_inner()
                        .find(|p| p.as_rule() == Rule::ident)
                        .map(|p| self.ident(p));
                }
                Rule::lbrace | Rule::rbrace => {}
                _ => {
                    if let Some(item) = self.item(c) {
                        items.push(item);
                    }
                }
            }
        }
        StakeholderDecl {
            name: name.unwrap_or_else(|| Ident {
                name: String::new(),
                span: Span::new(header_start, header_start),
            }),
            title: title.unwrap_or(Text {
                value: String::new(),
                span: Span::new(header_end, header_end),
                offsets: vec![header_end],
            }),
            binding,
            items,
            header_span: Span::new(header_start, header_end),
        }
    }

    fn item(&mut self, p: Pair<'_, Rule>) -> Option<Item> {
        let rule = p.as_rule();
        let span = self.span(&p);
        let mut ident = None;
        let mut text = None;
        let mut expr = None;
        let mut explain = None;
        let mut number = None;
        let mut score_group = None;
        for c in p.into_inner() {
            match c.as_rule() {
                Rule::ident => ident = Some(self.ident(c)),
                Rule::text => text = Some(self.text(c)),
                Rule::expr => expr = Some(self.expr(c)),
                Rule::explain => {
                    explain = c
                        .into_inner()
                        .find(|x| x.as_rule() == Rule::text)
                        .map(|t| self.text(t));
                }
                Rule::signed_number => number = Some((self.number(&c), self.span(&c))),
                Rule::score_rule => score_group = Some(self.score_group(c)),
                _ => {}
            }
        }
        let missing = || Ident {
            name: String::new(),
            span,
        };
        Some(match rule {
            Rule::description => Item::Description(text?),
            Rule::threshold => {
                let (value, span) = number?;
                Item::Threshold { value, span }
            }
            Rule::param => Item::Param {
                name: ident.unwrap_or_else(missing),
                value: expr?,
            },
            Rule::let_decl => Item::Let {
                name: ident.unwrap_or_else(missing),
                value: expr?,
            },
            Rule::timer | Rule::streak => Item::Accumulator {
                kind: if rule == Rule::timer {
                    AccumulatorKind::Cumulative
                } else {
                    AccumulatorKind::Resetting
                },
                name: ident.unwrap_or_else(missing),
                condition: expr?,
            },
            Rule::reason => Item::Reason {
                name: ident.unwrap_or_else(missing),
                title: text?,
                value: expr?,
                explain,
            },
            Rule::score => Item::Score {
                group: score_group?,
                span,
            },
            _ => return None,
        })
    }

    /// `rule(args)`; recursion bounded by the pre-scan's nesting limit.
    fn score_group(&self, p: Pair<'_, Rule>) -> ScoreGroup {
        let span = self.span(&p);
        let mut rule = None;
        let mut args = Vec::new();
        for c in p.into_inner() {
            match c.as_rule() {
                Rule::ident => rule = Some(self.ident(c)),
                Rule::score_arg => args.push(self.score_arg(c)),
                _ => {}
            }
        }
        ScoreGroup {
            rule: rule.unwrap_or(Ident {
                name: String::new(),
                span,
            }),
            args,
            span,
        }
    }

    fn score_arg(&self, p: Pair<'_, Rule>) -> ScoreArg {
        let mut part = None;
        let mut weight = None;
        for c in p.into_inner() {
            match c.as_rule() {
                Rule::ident => part = Some(ScorePart::Term(self.ident(c))),
                Rule::score_rule => part = Some(ScorePart::Group(self.score_group(c))),
                Rule::signed_number => weight = Some((self.number(&c), self.span(&c))),
                _ => {}
            }
        }
        ScoreArg {
            part: part.unwrap_or(ScorePart::Term(Ident {
                name: String::new(),
                span: Span::default(),
            })),
            weight,
        }
    }

    fn number(&self, p: &Pair<'_, Rule>) -> f64 {
        // The grammar only admits decimal numbers, which `f64::from_str` always reads (huge
        // ones become infinite; the checker rejects those).
        p.as_str().parse().unwrap_or(f64::NAN)
    }

    fn text(&mut self, p: Pair<'_, Rule>) -> Text {
        let span = self.span(&p);
        let mut value = String::new();
        let mut offsets = Vec::new();
        for s in p.into_inner() {
            let Some(inner) = s.into_inner().next() else {
                continue;
            };
            let base = self.offset + inner.as_span().start();
            let raw = inner.as_str();
            let mut chars = raw.char_indices().peekable();
            while let Some((i, c)) = chars.next() {
                if c != '\\' {
                    let start = value.len();
                    value.push(c);
                    offsets.extend((0..value.len() - start).map(|k| base + i + k));
                    continue;
                }
                let Some((j, e)) = chars.next() else { break };
                let resolved = match e {
                    'n' => Some('\n'),
                    't' => Some('\t'),
                    '"' => Some('"'),
                    '\\' => Some('\\'),
                    _ => None,
                };
                match resolved {
                    Some(r) => {
                        value.push(r);
                        offsets.push(base + i);
                    }
                    None => {
                        let esp = Span::new(base + i, base + j + e.len_utf8());
                        self.sink
                            .error("E0402", esp, format!("unknown escape `\\{e}` in a string"))
                            .label("not an escape")
                            .hint("the escapes are `\\\"`, `\\\\`, `\\n` and `\\t`");
                    }
                }
            }
        }
        offsets.push(span.end.saturating_sub(1));
        Text {
            value,
            span,
            offsets,
        }
    }

    fn expr(&mut self, p: Pair<'_, Rule>) -> Expr {
        let span = self.span(&p);
        let rule = p.as_rule();
        let mut children: Vec<Pair<'_, Rule>> = p.into_inner().collect();
        match rule {
            Rule::expr => match children.pop() {
                Some(c) => self.expr(c),
                None => bad(span),
            },
            Rule::if_expr => {
                let mut es = children
                    .into_iter()
                    .filter(|c| c.as_rule() == Rule::expr)
                    .map(|c| self.expr(c));
                let cond = es.next().unwrap_or_else(|| bad(span));
                let then = es.next().unwrap_or_else(|| bad(span));
                let otherwise = es.next().unwrap_or_else(|| bad(span));
                Expr {
                    kind: ExprKind::If {
                        cond: Box::new(cond),
                        then: Box::new(then),
                        otherwise: Box::new(otherwise),
                    },
                    span,
                }
            }
            Rule::or_expr | Rule::and_expr => {
                let mut operands: Vec<Expr> = children
                    .into_iter()
                    .filter(|c| !matches!(c.as_rule(), Rule::kw_or | Rule::kw_and))
                    .map(|c| self.expr(c))
                    .collect();
                if operands.len() == 1 {
                    return operands.pop().unwrap_or_else(|| bad(span));
                }
                let op = if rule == Rule::or_expr {
                    LogicOp::Or
                } else {
                    LogicOp::And
                };
                Expr {
                    kind: ExprKind::Logic { op, operands },
                    span,
                }
            }
            Rule::not_expr => {
                let count = children
                    .iter()
                    .filter(|c| c.as_rule() == Rule::kw_not)
                    .count();
                let operand = match children.pop() {
                    Some(c) => self.expr(c),
                    None => bad(span),
                };
                if count == 0 {
                    return operand;
                }
                Expr {
                    kind: ExprKind::Not {
                        count,
                        operand: Box::new(operand),
                    },
                    span,
                }
            }
            Rule::cmp_expr => {
                let mut it = children.into_iter();
                let lhs = match it.next() {
                    Some(c) => self.expr(c),
                    None => bad(span),
                };
                let Some(op_pair) = it.next() else {
                    return lhs;
                };
                let op = match op_pair.as_rule() {
                    Rule::op_lt => CmpOp::Lt,
                    Rule::op_le => CmpOp::Le,
                    Rule::op_gt => CmpOp::Gt,
                    Rule::op_ge => CmpOp::Ge,
                    Rule::op_eq => CmpOp::Eq,
                    _ => CmpOp::Ne,
                };
                let op_span = self.span(&op_pair);
                let rhs = match it.next() {
                    Some(c) => self.expr(c),
                    None => bad(span),
                };
                Expr {
                    kind: ExprKind::Compare {
                        op,
                        op_span,
                        lhs: Box::new(lhs),
                        rhs: Box::new(rhs),
                    },
                    span,
                }
            }
            Rule::sum | Rule::product => {
                let mut it = children.into_iter();
                let first = match it.next() {
                    Some(c) => self.expr(c),
                    None => bad(span),
                };
                let mut rest = Vec::new();
                while let Some(op_pair) = it.next() {
                    let op = match op_pair.as_rule() {
                        Rule::op_add => ArithOp::Add,
                        Rule::op_sub => ArithOp::Sub,
                        Rule::op_mul => ArithOp::Mul,
                        _ => ArithOp::Div,
                    };
                    let op_span = self.span(&op_pair);
                    let operand = match it.next() {
                        Some(c) => self.expr(c),
                        None => bad(span),
                    };
                    rest.push((op, op_span, operand));
                }
                if rest.is_empty() {
                    return first;
                }
                Expr {
                    kind: ExprKind::Arith {
                        first: Box::new(first),
                        rest,
                    },
                    span,
                }
            }
            Rule::unary => {
                let count = children
                    .iter()
                    .filter(|c| c.as_rule() == Rule::op_neg)
                    .count();
                let operand = match children.pop() {
                    Some(c) => self.expr(c),
                    None => bad(span),
                };
                if count == 0 {
                    return operand;
                }
                Expr {
                    kind: ExprKind::Neg {
                        count,
                        operand: Box::new(operand),
                    },
                    span,
                }
            }
            Rule::quantity => {
                let mut value = f64::NAN;
                let mut unit = None;
                for c in children {
                    match c.as_rule() {
                        Rule::number => value = self.number(&c),
                        Rule::unit => {
                            unit = Some(UnitText {
                                text: c.as_str().to_string(),
                                span: self.span(&c),
                            })
                        }
                        _ => {}
                    }
                }
                Expr {
                    kind: ExprKind::Number { value, unit },
                    span,
                }
            }
            Rule::boolean => {
                let v = children
                    .first()
                    .is_some_and(|c| c.as_rule() == Rule::kw_true);
                Expr {
                    kind: ExprKind::Bool(v),
                    span,
                }
            }
            Rule::name => Expr {
                kind: ExprKind::Name(
                    children
                        .first()
                        .map(|c| c.as_str().to_string())
                        .unwrap_or_default(),
                ),
                span,
            },
            Rule::paren => {
                let inner = children
                    .into_iter()
                    .find(|c| c.as_rule() == Rule::expr)
                    .map(|c| self.expr(c))
                    .unwrap_or_else(|| bad(span));
                Expr {
                    kind: ExprKind::Paren(Box::new(inner)),
                    span,
                }
            }
            Rule::call => {
                let mut func = None;
                let mut args = Vec::new();
                for c in children {
                    match c.as_rule() {
                        Rule::ident => func = Some(self.ident(c)),
                        Rule::arg => {
                            let mut name = None;
                            let mut value = None;
                            for a in c.into_inner() {
                                match a.as_rule() {
                                    Rule::arg_name => {
                                        name = a.into_inner().next().map(|i| self.ident(i))
                                    }
                                    Rule::expr => value = Some(self.expr(a)),
                                    _ => {}
                                }
                            }
                            args.push(Arg {
                                name,
                                value: value.unwrap_or_else(|| bad(span)),
                            });
                        }
                        _ => {}
                    }
                }
                Expr {
                    kind: ExprKind::Call {
                        func: func.unwrap_or(Ident {
                            name: String::new(),
                            span,
                        }),
                        args,
                    },
                    span,
                }
            }
            _ => bad(span),
        }
    }
}

/// A placeholder for a node the grammar guarantees; never reached for parsed input.
fn bad(span: Span) -> Expr {
    Expr {
        kind: ExprKind::Number {
            value: f64::NAN,
            unit: None,
        },
        span,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> (File, Vec<reasonable_base::text::Diagnostic>) {
        let mut sink = DiagSink::new("t.reasons", text);
        let f = parse_file(&mut sink);
        (f, sink.out)
    }

    #[test]
    fn parses_the_example_block() {
        let (f, d) = parse(
            "// driver\nstakeholder driver \"the driver\" {\n  threshold 0.7\n  param d_th = 12 m\n  \
             param k4 = 0.2 /s\n  let close = behind_vru and vru_distance < d_th\n  \
             timer t_behind while close\n  reason efficiency \"time efficiency\" =\n    \
             if close then decay(t_behind, above: 10 s, rate: k4) else 1\n    \
             explain \"followed for {t_behind}\"\n  score = product(efficiency)\n}\n",
        );
        assert!(d.is_empty(), "{d:?}");
        assert_eq!(f.stakeholders.len(), 1);
        let s = &f.stakeholders[0];
        assert_eq!(s.name.name, "driver");
        assert_eq!(s.title.value, "the driver");
        assert_eq!(s.items.len(), 7);
    }

    #[test]
    fn units_and_division_are_told_apart() {
        let (f, d) = parse(
            "stakeholder a \"A\" { let x = 0.2 /s\n let y = 10 / t_th\n let z = 1/exp(2)\n \
             let w = 30 km/h\n let v = 2 meters }",
        );
        assert!(d.is_empty(), "{d:?}");
        let units: Vec<Option<String>> = f.stakeholders[0]
            .items
            .iter()
            .map(|i| match i {
                Item::Let { value, .. } => match &value.kind {
                    ExprKind::Number { unit, .. } => unit.as_ref().map(|u| u.text.clone()),
                    _ => None,
                },
                _ => None,
            })
            .collect();
        assert_eq!(
            units,
            vec![
                Some("/s".to_string()),
                None,
                None,
                Some("km/h".to_string()),
                Some("meters".to_string())
            ]
        );
    }

    #[test]
    fn syntax_errors_name_what_was_expected() {
        let (_, d) = parse("stakeholder a \"A\" {\n  threshold\n  param x = 1\n}\n");
        assert_eq!(d.len(), 1);
        assert_eq!((d[0].line, d[0].column), (3, 3));
        assert_eq!(
            d[0].message,
            "syntax error: expected a number, found `param`"
        );
    }

    #[test]
    fn one_syntax_error_per_block() {
        let (f, d) = parse(
            "stakeholder a \"A\" { let = 1 }\nstakeholder b \"B\" { let x = }\n\
             stakeholder c \"C\" { let y = 2 }\n",
        );
        assert_eq!(d.len(), 2, "{d:?}");
        assert_eq!(f.stakeholders.len(), 1);
    }

    #[test]
    fn unclosed_block_hint_points_at_the_brace() {
        let (_, d) = parse("stakeholder a \"A\" {\n  let x = 1\n");
        assert_eq!(d.len(), 1);
        assert!(
            d[0].hint
                .as_deref()
                .unwrap_or("")
                .contains("opened with `{` at 1:19"),
            "{:?}",
            d[0]
        );
    }
}
