//! The score line: the combination rules (nested ones too), each term used exactly once, and
//! the weights, normalised within each rule.

use super::*;

/// What the score line checks produce: the tree, and each term's effective weight (the
/// product of its normalised weights along the nesting).
pub(super) struct ScoreLine {
    pub combination: Combination,
    pub weights: Vec<f64>,
}

impl Checker<'_, '_, '_> {
    pub(super) fn score_line(
        &mut self,
        score: Option<(&ast::ScoreGroup, Span)>,
        terms: &[TermAst<'_>],
        decl: &ast::StakeholderDecl,
    ) -> ScoreLine {
        let flat = |n: usize| ScoreLine {
            combination: Combination {
                rule: CombinationRule::Product,
                group: 0,
                parts: (0..n)
                    .map(|i| CombinationPart {
                        weight: 1.0,
                        of: Combined::Term(i),
                    })
                    .collect(),
            },
            weights: vec![1.0; n],
        };
        if terms.is_empty() {
            self.sink
                .error(
                    "E0106",
                    decl.header_span,
                    format!("stakeholder `{}` has no reason terms", self.stakeholder),
                )
                .label("no `reason` in this block")
                .hint("add one, e.g. `reason comfort \"comfort\" = decay(t_close, above: t_th, rate: k)`");
            return flat(0);
        }
        let term_list = terms
            .iter()
            .map(|t| t.name.name.as_str())
            .collect::<Vec<_>>()
            .join(", ");
        let Some((top, _span)) = score else {
            self.sink
                .error(
                    "E0105",
                    decl.header_span,
                    format!("stakeholder `{}` has no `score` line", self.stakeholder),
                )
                .label("how do its terms combine?")
                .hint(format!("add e.g. `score = product({term_list})`"));
            return flat(terms.len());
        };
        let mut listed = vec![false; terms.len()];
        let mut groups = 0;
        let (combination, top_rule) = self.score_group(top, terms, &mut listed, &mut groups);
        for (i, t) in terms.iter().enumerate() {
            if !listed[i] {
                self.sink
                    .error(
                        "E0107",
                        t.name.span,
                        format!("reason term `{}` is not used in the score", t.name.name),
                    )
                    .label("never combined")
                    .hint(format!(
                        "add it to the score, e.g. `score = {}({term_list})`, or remove it",
                        top_rule.map_or("product", CombinationRule::keyword)
                    ));
            }
        }
        let mut weights = vec![1.0; terms.len()];
        effective_weights(&combination, 1.0, &mut weights);
        ScoreLine {
            combination,
            weights,
        }
    }

    /// One `rule(...)`, numbered in the order written (the outer one is 0). Returns the rule
    /// as written too (`None` when unknown; the tree then says `product`).
    fn score_group(
        &mut self,
        g: &ast::ScoreGroup,
        terms: &[TermAst<'_>],
        listed: &mut [bool],
        groups: &mut usize,
    ) -> (Combination, Option<CombinationRule>) {
        let group = *groups;
        *groups += 1;
        let rule_id = &g.rule;
        let rule = match words::RULES.iter().find(|r| r.keyword() == rule_id.name) {
            Some(rule) => Some(*rule),
            None => {
                let other = rule_id.name.as_str();
                let hint = reasonable_base::text::did_you_mean(
                    other,
                    words::RULES.iter().map(|r| r.keyword()),
                )
                .map(|h| format!("{h} The rules are: product, min, geomean, mean"))
                .unwrap_or_else(|| "the rules are: product, min, geomean, mean".to_string());
                self.sink
                    .error(
                        "E0109",
                        rule_id.span,
                        format!("unknown combination rule `{other}`"),
                    )
                    .label("not a rule")
                    .hint(hint);
                None
            }
        };
        let weighted = matches!(
            rule,
            Some(CombinationRule::GeometricMean | CombinationRule::ArithmeticMean)
        );
        let mut parts = Vec::with_capacity(g.args.len());
        for a in &g.args {
            let of = match &a.part {
                ast::ScorePart::Group(inner) => {
                    let (c, _) = self.score_group(inner, terms, listed, groups);
                    Some(Combined::Group(c))
                }
                ast::ScorePart::Term(term) => self.score_term(term, terms, listed),
            };
            let mut weight = 1.0;
            if let Some((w, wspan)) = a.weight {
                if rule.is_some() && !weighted {
                    self.sink
                        .error(
                            "E0110",
                            wspan,
                            format!("`{}` takes no weights", rule_id.name),
                        )
                        .label("weight")
                        .hint("weights apply to `geomean` and `mean`");
                } else if !(w.is_finite() && w > 0.0) {
                    self.sink
                        .error(
                            "E0110",
                            wspan,
                            format!(
                                "a weight must be a positive number, found {}",
                                units::format_number(w, None)
                            ),
                        )
                        .label("not positive");
                } else {
                    weight = w;
                }
            }
            if let Some(of) = of {
                parts.push(CombinationPart { weight, of });
            }
        }
        if weighted {
            let total: f64 = parts.iter().map(|p| p.weight).sum();
            if total > 0.0 {
                for p in &mut parts {
                    p.weight /= total;
                }
            }
        }
        (
            Combination {
                rule: rule.unwrap_or(CombinationRule::Product),
                group,
                parts,
            },
            rule,
        )
    }

    /// A term in the score: known, and not listed before anywhere in the line.
    fn score_term(
        &mut self,
        term: &Ident,
        terms: &[TermAst<'_>],
        listed: &mut [bool],
    ) -> Option<Combined> {
        match terms.iter().position(|t| t.name.name == term.name) {
            Some(i) if listed[i] => {
                self.sink
                    .error(
                        "E0108",
                        term.span,
                        format!("term `{}` is listed twice in the score", term.name),
                    )
                    .label("again")
                    .hint("list each term once; use a weight with `geomean` or `mean`");
                None
            }
            Some(i) => {
                listed[i] = true;
                Some(Combined::Term(i))
            }
            None => {
                let hint = match self.decls.get(&term.name) {
                    Some(&(d, _)) => Some(format!(
                        "`{}` is a {}; only `reason` terms are combined in the score",
                        term.name,
                        d.kind_name()
                    )),
                    None => reasonable_base::text::did_you_mean(
                        &term.name,
                        terms.iter().map(|t| t.name.name.as_str()),
                    ),
                };
                self.sink
                    .error(
                        "E0108",
                        term.span,
                        format!(
                            "unknown reason term `{}` in the score of `{}`",
                            term.name, self.stakeholder
                        ),
                    )
                    .label("not a term")
                    .maybe_hint(hint);
                None
            }
        }
    }
}

/// Each term's weight in the score: the product of its normalised weights along the nesting.
fn effective_weights(c: &Combination, above: f64, out: &mut [f64]) {
    for p in &c.parts {
        let w = above * p.weight;
        match &p.of {
            Combined::Term(i) => {
                if let Some(slot) = out.get_mut(*i) {
                    *slot = w;
                }
            }
            Combined::Group(inner) => effective_weights(inner, w, out),
        }
    }
}
