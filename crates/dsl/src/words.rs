//! The language's words, in one place: keywords (reserved, never names), the built-in
//! functions with their arities, the combination rules, and the unit words with their common
//! misspellings. The grammar (`grammar/reasons.pest`) spells the keywords and unit syntax for
//! the parser; a test keeps its `keyword` rule and [`KEYWORDS`] the same.

use std::f64::consts::PI;

use crate::ir::{CombinationRule, Func};
use crate::units::Unit;

/// Every reserved word.
pub(crate) const KEYWORDS: &[&str] = &[
    "stakeholder",
    "description",
    "threshold",
    "param",
    "let",
    "timer",
    "streak",
    "while",
    "reason",
    "explain",
    "score",
    "if",
    "then",
    "else",
    "and",
    "or",
    "not",
    "true",
    "false",
    "for",
    "each",
];

/// Words that begin a declaration: an `if` cannot stay open across one.
pub(crate) const STATEMENT_KEYWORDS: &[&str] = &[
    "stakeholder",
    "description",
    "threshold",
    "param",
    "let",
    "timer",
    "streak",
    "reason",
    "explain",
    "score",
];

/// The words that begin an item of a stakeholder block (reported together as "a
/// declaration" when the parser expects any of them).
pub(crate) const ITEM_KEYWORDS: &[&str] = &[
    "description",
    "threshold",
    "param",
    "let",
    "timer",
    "streak",
    "reason",
    "score",
];

/// A built-in function: how many arguments it takes and how to write it.
#[derive(Debug, Clone, Copy)]
pub(crate) struct FunctionWord {
    pub(crate) name: &'static str,
    /// What it compiles to (`None`: `decay`, which the checker rewrites into lower terms).
    pub(crate) func: Option<Func>,
    pub(crate) min_args: usize,
    /// `usize::MAX`: any number from `min_args`.
    pub(crate) max_args: usize,
    pub(crate) usage: &'static str,
}

/// The built-in functions. `decay` and the aggregates take named arguments and are checked
/// on their own.
pub(crate) const FUNCTIONS: &[FunctionWord] = &[
    FunctionWord {
        name: "exp",
        func: Some(Func::Exp),
        min_args: 1,
        max_args: 1,
        usage: "`exp(x)`, with x a plain number",
    },
    FunctionWord {
        name: "abs",
        func: Some(Func::Abs),
        min_args: 1,
        max_args: 1,
        usage: "`abs(x)`",
    },
    FunctionWord {
        name: "min",
        func: Some(Func::Min),
        min_args: 2,
        max_args: usize::MAX,
        usage: "`min(a, b, ...)` with at least two values in one unit",
    },
    FunctionWord {
        name: "max",
        func: Some(Func::Max),
        min_args: 2,
        max_args: usize::MAX,
        usage: "`max(a, b, ...)` with at least two values in one unit",
    },
    FunctionWord {
        name: "clamp",
        func: Some(Func::Clamp),
        min_args: 3,
        max_args: 3,
        usage: "`clamp(x, low, high)`, all in one unit",
    },
    FunctionWord {
        name: "decay",
        func: None,
        min_args: 1,
        max_args: 1,
        usage: "`decay(x, above: threshold, rate: k)` or `decay(x, below: threshold, rate: k)`",
    },
    // Aggregates over agents (`min` and `max` with one named argument are too): checked on
    // their own, listed here for the hints.
    FunctionWord {
        name: "any",
        func: None,
        min_args: 1,
        max_args: 1,
        usage: "`any(cyclists: condition)`",
    },
    FunctionWord {
        name: "all",
        func: None,
        min_args: 1,
        max_args: 1,
        usage: "`all(agents: condition)`",
    },
    FunctionWord {
        name: "count",
        func: None,
        min_args: 1,
        max_args: 1,
        usage: "`count(agents: condition)`",
    },
];

/// The function named `name`.
pub(crate) fn function(name: &str) -> Option<&'static FunctionWord> {
    FUNCTIONS.iter().find(|f| f.name == name)
}

/// Every function's name, for hints.
pub(crate) fn function_names() -> impl Iterator<Item = &'static str> + Clone {
    FUNCTIONS.iter().map(|f| f.name)
}

/// The combination rules of a score line (each spelled by [`CombinationRule::keyword`]).
pub(crate) const RULES: &[CombinationRule] = &[
    CombinationRule::Product,
    CombinationRule::Min,
    CombinationRule::GeometricMean,
    CombinationRule::ArithmeticMean,
];

/// The unit words a file may use, their dimension and their size in SI.
pub(crate) const UNIT_WORDS: &[(&str, Unit, f64)] = &[
    ("m", Unit::METRE, 1.0),
    ("km", Unit::METRE, 1000.0),
    ("s", Unit::SECOND, 1.0),
    ("ms", Unit::SECOND, 0.001),
    ("h", Unit::SECOND, 3600.0),
    ("rad", Unit::RADIAN, 1.0),
    ("deg", Unit::RADIAN, PI / 180.0),
];

/// Common spellings that are not unit words (lower case), and what to write instead.
pub(crate) const UNIT_ALIASES: &[(&[&str], &str)] = &[
    (&["meter", "meters", "metre", "metres", "mtr"], "m"),
    (
        &["kilometer", "kilometers", "kilometre", "kilometres"],
        "km",
    ),
    (&["sec", "secs", "second", "seconds"], "s"),
    (&["msec", "millisecond", "milliseconds"], "ms"),
    (&["hr", "hrs", "hour", "hours"], "h"),
    (&["kph", "kmh", "kmph"], "km/h"),
    (&["mps"], "m/s"),
    (&["degree", "degrees", "°"], "deg"),
    (&["radian", "radians"], "rad"),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grammar_reserves_exactly_the_keywords() {
        let grammar = include_str!("../../../grammar/reasons.pest");
        let rule = grammar
            .split("\nkeyword = @{")
            .nth(1)
            .and_then(|r| r.split('}').next())
            .expect("the grammar has a keyword rule");
        let mut in_grammar: Vec<&str> = rule.split('"').skip(1).step_by(2).collect();
        let mut listed = KEYWORDS.to_vec();
        in_grammar.sort_unstable();
        listed.sort_unstable();
        assert_eq!(in_grammar, listed);
        for word in STATEMENT_KEYWORDS.iter().chain(ITEM_KEYWORDS) {
            assert!(KEYWORDS.contains(word), "{word}");
        }
    }
}
