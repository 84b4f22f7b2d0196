//! The score line: the combination rule and the (normalised) weights of the terms.

use super::*;

impl Checker<'_, '_, '_> {
    pub(super) fn score_line(
        &mut self,
        score: Option<(&Ident, &[ast::ScoreArg], Span)>,
        terms: &[TermAst<'_>],
        decl: &ast::StakeholderDecl,
    ) -> (CombinationRule, Vec<f64>) {
        let mut weights = vec![1.0; terms.len()];
        if terms.is_empty() {
            self.sink
                .error(
                    "E0106",
                    decl.header_span,
                    format!("stakeholder `{}` has no reason terms", self.stakeholder),
                )
                .label("no `reason` in this block")
                .hint("add one, e.g. `reason comfort \"comfort\" = decay(t_close, above: t_th, rate: k)`");
            return (CombinationRule::Product, weights);
        }
        let term_list = terms
            .iter()
            .map(|t| t.name.name.as_str())
            .collect::<Vec<_>>()
            .join(", ");
        let Some((rule_id, args, _span)) = score else {
            self.sink
                .error(
                    "E0105",
                    decl.header_span,
                    format!("stakeholder `{}` has no `score` line", self.stakeholder),
                )
                .label("how do its terms combine?")
                .hint(format!("add e.g. `score = product({term_list})`"));
            return (CombinationRule::Product, weights);
        };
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
        let mut listed = vec![false; terms.len()];
        for a in args {
            let idx = terms.iter().position(|t| t.name.name == a.term.name);
            match idx {
                Some(i) if listed[i] => {
                    self.sink
                        .error(
                            "E0108",
                            a.term.span,
                            format!("term `{}` is listed twice in the score", a.term.name),
                        )
                        .label("again")
                        .hint("list each term once; use a weight with `geomean` or `mean`");
                }
                Some(i) => {
                    listed[i] = true;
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
                            weights[i] = w;
                        }
                    }
                }
                None => {
                    let hint = match self.decls.get(&a.term.name) {
                        Some(&(d, _)) => Some(format!(
                            "`{}` is a {}; only `reason` terms are combined in the score",
                            a.term.name,
                            d.kind_name()
                        )),
                        None => reasonable_base::text::did_you_mean(
                            &a.term.name,
                            terms.iter().map(|t| t.name.name.as_str()),
                        ),
                    };
                    self.sink
                        .error(
                            "E0108",
                            a.term.span,
                            format!(
                                "unknown reason term `{}` in the score of `{}`",
                                a.term.name, self.stakeholder
                            ),
                        )
                        .label("not a term")
                        .maybe_hint(hint);
                }
            }
        }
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
                        rule.map_or("product", CombinationRule::keyword)
                    ));
            }
        }
        let rule = rule.unwrap_or(CombinationRule::Product);
        if weighted {
            let total: f64 = weights.iter().sum();
            if total > 0.0 {
                for w in &mut weights {
                    *w /= total;
                }
            }
        }
        (rule, weights)
    }
}
