//! Other road users: a stakeholder bound to agents (`stakeholder cyclist "the cyclist" for
//! each cyclist`) has one instance per matching agent, its agent signals that agent's; an
//! aggregate (`any(cyclists: following)`, `all`, `count`, `min`, `max`) reads its body for
//! every matching agent and combines the values. Anywhere else an agent signal has no value.

use super::*;
use crate::vocab::AgentSelector;

/// What an aggregate over agents says in an error.
const AGGREGATE_USAGE: &str = "write e.g. `any(cyclists: following and ref_distance < 12 m)`, \
     `count(agents: in_ego_lane)` or `min(vru: clearance)`: the agents, a colon, then what to \
     read for each";

impl Checker<'_, '_, '_> {
    /// The `for each <word>` of the header, checked against the vocabulary's kinds.
    pub(super) fn binding(
        &mut self,
        decl: &ast::StakeholderDecl,
    ) -> Option<(String, AgentSelector)> {
        let word = decl.binding.as_ref()?;
        match self.vocab.selector(&word.name) {
            Some(selector) => Some((word.name.clone(), selector)),
            None => {
                let hint =
                    reasonable_base::text::did_you_mean(&word.name, self.vocab.selector_words())
                        .unwrap_or_else(|| {
                            format!("a stakeholder is bound to one of: {}", self.selector_list())
                        });
                self.sink
                    .error(
                        "E0501",
                        word.span,
                        format!("`{}` is not a kind of agent", word.name),
                    )
                    .label("not a kind of agent")
                    .hint(hint);
                None
            }
        }
    }

    fn selector_list(&self) -> String {
        self.vocab.selector_words().collect::<Vec<_>>().join(", ")
    }

    /// An agent signal read where no agent is meant.
    pub(super) fn agent_signal_outside(&mut self, n: &str, span: Span) -> TExpr {
        self.sink
            .error(
                "E0502",
                span,
                format!("`{n}` is about another road user, but no agent is meant here"),
            )
            .label("which agent's?")
            .hint(format!(
                "bind the stakeholder to agents (`stakeholder {} \"...\" for each cyclist {{`: \
                 one instance per cyclist, each reading its own), or read it for every agent \
                 in an aggregate, e.g. `any(cyclists: {n} ...)` or `min(agents: {n})`",
                self.stakeholder
            ));
        TExpr::error(span)
    }

    /// A let reading the bound agent, or a timer, inside an aggregate's body.
    pub(super) fn bound_value_in_aggregate(&mut self, n: &str, what: &str, span: Span) -> TExpr {
        let why = if what == "timer" {
            "a timer counts for the whole stakeholder, not for each agent"
        } else {
            "it reads this stakeholder's own agent, while the aggregate reads each agent in turn"
        };
        self.sink
            .error(
                "E0504",
                span,
                format!("{what} `{n}` cannot be read inside an aggregate: {why}"),
            )
            .label(format!("a {what}"))
            .hint(
                "inside `any(...)`, `all`, `count`, `min` and `max` read signals (each agent's), \
                 parameters and lets of those; combine with the rest outside, e.g. \
                 `any(cyclists: following) and t_behind > t_th`",
            );
        TExpr::error(span)
    }

    /// Whether a call of `name` with these arguments is an aggregate over agents: `any`,
    /// `all`, `count`, or `min`/`max` with one named argument.
    pub(super) fn is_aggregate(name: &str, args: &[ast::Arg]) -> bool {
        matches!(name, "any" | "all" | "count")
            || (matches!(name, "min" | "max") && args.len() == 1 && args[0].name.is_some())
    }

    pub(super) fn aggregate(&mut self, func: &Ident, args: &[ast::Arg], span: Span) -> TExpr {
        let name = func.name.as_str();
        let op = match name {
            "any" => AggOp::Any,
            "all" => AggOp::All,
            "count" => AggOp::Count,
            "min" => AggOp::Min,
            _ => AggOp::Max,
        };
        let [arg] = args else {
            for a in args {
                self.body(&a.value);
            }
            self.sink
                .error(
                    "E0503",
                    func.span,
                    format!(
                        "`{name}` over agents takes one argument, found {}",
                        args.len()
                    ),
                )
                .label("one `agents: value` argument")
                .hint(AGGREGATE_USAGE);
            return TExpr::error(span);
        };
        let Some(word) = &arg.name else {
            self.body(&arg.value);
            self.sink
                .error(
                    "E0503",
                    arg.value.span,
                    format!("`{name}` needs the agents it ranges over"),
                )
                .label("which agents?")
                .hint(AGGREGATE_USAGE);
            return TExpr::error(span);
        };
        let Some(selector) = self.vocab.selector(&word.name) else {
            self.body(&arg.value);
            let hint = reasonable_base::text::did_you_mean(
                &word.name,
                self.vocab
                    .selector_words()
                    .flat_map(|w| [w.to_owned(), format!("{w}s")])
                    .collect::<Vec<_>>()
                    .iter()
                    .map(String::as_str),
            )
            .map(|h| format!("{h} {AGGREGATE_USAGE}"))
            .unwrap_or_else(|| {
                format!(
                    "the agents are one of: {} (or their plurals); {AGGREGATE_USAGE}",
                    self.selector_list()
                )
            });
            self.sink
                .error(
                    "E0503",
                    word.span,
                    format!("`{}` is not a kind of agent", word.name),
                )
                .label("not a kind of agent")
                .hint(hint);
            return TExpr::error(span);
        };
        if self.in_aggregate {
            self.sink
                .error(
                    "E0503",
                    func.span,
                    format!("`{name}` over agents inside another aggregate"),
                )
                .label("nested aggregate")
                .hint(
                    "an aggregate's body reads one agent at a time; compute the inner aggregate \
                     in a `let` and combine the two outside",
                );
            return TExpr::error(span);
        }
        let body = self.body(&arg.value);
        let ty = match op {
            AggOp::Any | AggOp::All => {
                if !self.want_bool(&body, &format!("`{name}` over agents tests a condition")) {
                    return TExpr::error(span);
                }
                Ty::Bool
            }
            AggOp::Count => {
                if !self.want_bool(&body, "`count` over agents counts where a condition holds") {
                    return TExpr::error(span);
                }
                Ty::Num(Unit::DIMENSIONLESS)
            }
            AggOp::Min | AggOp::Max => {
                if !self.want_num(&body, &format!("`{name}` over agents takes a number")) {
                    return TExpr::error(span);
                }
                match body.ty {
                    Ty::Zero => Ty::Num(Unit::DIMENSIONLESS),
                    ty => ty,
                }
            }
        };
        TExpr::new(
            Ex::Aggregate {
                op,
                selector,
                body: Box::new(body),
            },
            ty,
            span,
        )
    }

    /// An aggregate's body: its agent signals are the iterated agent's.
    fn body(&mut self, e: &ast::Expr) -> TExpr {
        let outer = std::mem::replace(&mut self.in_aggregate, true);
        let t = self.expr(e);
        self.in_aggregate = outer;
        t
    }

    /// `{agent}` and `{agent_kind}` in an explanation: the bound agent's id and kind.
    pub(super) fn agent_placeholder(&mut self, name: &str, span: Span) -> Option<Piece> {
        let piece = match name {
            "agent" => Piece::AgentId,
            "agent_kind" => Piece::AgentKind,
            _ => return None,
        };
        if !self.bound {
            self.sink
                .error(
                    "E0505",
                    span,
                    format!("`{{{name}}}` names the stakeholder's agent, but it has none"),
                )
                .label("not bound to agents")
                .hint(format!(
                    "bind the stakeholder with `for each <kind>` after its title, e.g. \
                     `stakeholder {} \"...\" for each cyclist {{`",
                    self.stakeholder
                ));
        }
        Some(piece)
    }
}
