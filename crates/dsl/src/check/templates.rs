//! Explanation templates: `{name}` and `{name:.2}` placeholders, resolved against what the
//! term reads.

use super::*;

impl Checker<'_, '_, '_> {
    pub(super) fn template(&mut self, text: &ast::Text, params: &[Option<IrParam>]) -> Vec<Piece> {
        let s = text.value.as_str();
        let mut pieces = Vec::new();
        let mut lit = String::new();
        let mut i = 0;
        let bytes = s.as_bytes();
        while i < bytes.len() {
            let c = bytes[i];
            if c == b'{' && bytes.get(i + 1) == Some(&b'{') {
                lit.push('{');
                i += 2;
                continue;
            }
            if c == b'}' && bytes.get(i + 1) == Some(&b'}') {
                lit.push('}');
                i += 2;
                continue;
            }
            if c == b'}' {
                self.sink
                    .error(
                        "E0401",
                        text.sub_span(i, i + 1),
                        "unmatched `}` in an explanation",
                    )
                    .label("no `{` before it")
                    .hint("write `}}` for a literal brace");
                i += 1;
                continue;
            }
            if c != b'{' {
                let ch_len = s[i..].chars().next().map_or(1, char::len_utf8);
                lit.push_str(&s[i..i + ch_len]);
                i += ch_len;
                continue;
            }
            let Some(close) = s[i + 1..].find('}').map(|k| i + 1 + k) else {
                self.sink
                    .error(
                        "E0401",
                        text.sub_span(i, i + 1),
                        "unclosed `{` in an explanation",
                    )
                    .label("placeholder starts here")
                    .hint("write `{name}` to insert a value, `{{` for a literal brace");
                break;
            };
            let inner = &s[i + 1..close];
            let span = text.sub_span(i, close + 1);
            if !lit.is_empty() {
                pieces.push(Piece::Text(std::mem::take(&mut lit)));
            }
            if let Some(p) = self.placeholder(inner, span, params) {
                pieces.push(p);
            }
            i = close + 1;
        }
        if !lit.is_empty() {
            pieces.push(Piece::Text(lit));
        }
        pieces
    }

    pub(super) fn placeholder(
        &mut self,
        inner: &str,
        span: Span,
        params: &[Option<IrParam>],
    ) -> Option<Piece> {
        let (name, spec) = match inner.split_once(':') {
            Some((n, s)) => (n.trim(), Some(s.trim())),
            None => (inner.trim(), None),
        };
        if !self.decls.contains_key(name)
            && let Some(piece) = self.agent_placeholder(name, span)
        {
            return self.bound.then_some(piece);
        }
        let (what, ty, mut display) = if let Some(&(d, _)) = self.decls.get(name) {
            self.used.insert(d);
            match d {
                Decl::Param(i) => (
                    ValueRef::Sym(Sym::Param(i)),
                    self.param_ty.get(i).copied().unwrap_or(Ty::Error),
                    params
                        .get(i)
                        .and_then(|p| p.as_ref())
                        .and_then(|p| p.display.clone()),
                ),
                Decl::Let(i) => (
                    ValueRef::Sym(Sym::Let(i)),
                    self.let_ty.get(i).copied().unwrap_or(Ty::Error),
                    None,
                ),
                Decl::Acc(i) => (ValueRef::Sym(Sym::Acc(i)), Ty::Num(Unit::SECOND), None),
                Decl::Term(i) => (ValueRef::Term(i), Ty::Num(Unit::DIMENSIONLESS), None),
            }
        } else if let Some(id) = self.vocab.id(name) {
            if !self.bound
                && self
                    .vocab
                    .spec(id)
                    .is_some_and(|s| s.scope == SignalScope::Agent)
            {
                self.agent_signal_outside(name, span);
                return None;
            }
            let ty = match self.vocab.spec(id).map(|s| s.ty) {
                Some(ValueType::Bool) => Ty::Bool,
                Some(ValueType::Number(u)) => Ty::Num(u),
                None => Ty::Error,
            };
            (ValueRef::Sym(Sym::Signal(id)), ty, None)
        } else {
            let candidates: Vec<&str> = self
                .decls
                .keys()
                .map(String::as_str)
                .chain(self.vocab.names())
                .collect();
            let hint = if name.is_empty() {
                Some("write a name between the braces, e.g. `{t_behind}`".to_string())
            } else if let Some(whose) = self.others.whose(name, &self.stakeholder) {
                Some(format!(
                    "{whose}; a stakeholder reads only its own names and the signals"
                ))
            } else {
                words::signal_synonym(name)
                    .filter(|s| self.vocab.id(s).is_some())
                    .map(|s| format!("did you mean `{s}`?"))
                    .or_else(|| {
                        reasonable_base::text::did_you_mean(name, candidates.iter().copied())
                    })
            };
            self.sink
                .error(
                    "E0401",
                    span,
                    format!("unknown name `{name}` in an explanation"),
                )
                .label("not a signal, parameter, let, timer or term of this stakeholder")
                .maybe_hint(hint);
            return None;
        };
        let mut decimals = None;
        if let Some(spec) = spec {
            let mut rest = spec;
            if let Some(r) = rest.strip_prefix('.') {
                let n = r.find(|c: char| !c.is_ascii_digit()).unwrap_or(r.len());
                match r[..n].parse::<usize>() {
                    Ok(d) if d <= 9 => decimals = Some(d),
                    _ => {
                        self.sink
                            .error(
                                "E0401",
                                span,
                                "a precision is written `.N` with N from 0 to 9",
                            )
                            .label("bad precision")
                            .hint("e.g. `{t_behind:.1}` or `{ego_speed:.0 km/h}`");
                        return None;
                    }
                }
                rest = r[n..].trim_start();
            }
            if !rest.is_empty() {
                match units::parse_unit(rest) {
                    Ok(p) if ty.unit() == Some(p.unit) => {
                        display = Some(DisplayUnit {
                            label: rest.to_string(),
                            scale: p.scale,
                        })
                    }
                    Ok(p) => {
                        self.sink
                            .error(
                                "E0401",
                                span,
                                format!(
                                    "`{name}` is {}, it cannot be shown in {rest} ({})",
                                    ty.describe(),
                                    p.unit.describe()
                                ),
                            )
                            .label("unit mismatch");
                        return None;
                    }
                    Err(e) => {
                        self.sink
                            .error("E0401", span, format!("{} in an explanation", e.message))
                            .label("bad unit")
                            .maybe_hint(e.hint);
                        return None;
                    }
                }
            }
        }
        Some(Piece::Value {
            what,
            ty,
            decimals,
            display,
        })
    }

    // ---- the score line -----------------------------------------------------------------
}
