//! The language's words, in one place: keywords (reserved, never names), the built-in
//! functions with their arities, the combination rules and the signals' synonyms (the unit
//! words and their common misspellings are the units' own, in `units.rs`). The grammar (`grammar/reasons.pest`) spells the keywords and unit syntax for
//! the parser; a test keeps its `keyword` rule and [`KEYWORDS`] the same.

use crate::ir::{CombinationRule, Func};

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
        name: "sqrt",
        func: Some(Func::Sqrt),
        min_args: 1,
        max_args: 1,
        usage: "`sqrt(x)`; the unit of x must have even exponents (`sqrt(4 m²)` is 2 m)",
    },
    FunctionWord {
        name: "ln",
        func: Some(Func::Ln),
        min_args: 1,
        max_args: 1,
        usage: "`ln(x)`, the natural logarithm, with x a plain number",
    },
    FunctionWord {
        name: "pow",
        func: Some(Func::Pow),
        min_args: 2,
        max_args: 2,
        usage: "`pow(x, p)` with p a constant: any p for a plain number x, a whole number p \
                when x has a unit",
    },
    FunctionWord {
        name: "tan",
        func: Some(Func::Tan),
        min_args: 1,
        max_args: 1,
        usage: "`tan(x)`, with x an angle (rad, deg) or a plain number",
    },
    FunctionWord {
        name: "sigmoid",
        func: Some(Func::Sigmoid),
        min_args: 1,
        max_args: 1,
        usage: "`sigmoid(x)` = 1 / (1 + e^-x), with x a plain number",
    },
    FunctionWord {
        name: "previous",
        func: Some(Func::Previous),
        min_args: 1,
        max_args: 1,
        usage: "`previous(x)`: x at the previous step (x itself at the first)",
    },
    FunctionWord {
        name: "rate",
        func: Some(Func::Rate),
        min_args: 1,
        max_args: 1,
        usage: "`rate(x)`: (x - previous(x)) / dt, in x's unit per second (0 at the first step)",
    },
    FunctionWord {
        name: "highest",
        func: Some(Func::Highest),
        min_args: 1,
        max_args: 1,
        usage: "`highest(x)`: the largest x since the run started",
    },
    FunctionWord {
        name: "lowest",
        func: Some(Func::Lowest),
        min_args: 1,
        max_args: 1,
        usage: "`lowest(x)`: the smallest x since the run started",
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

/// Words people write for a signal, and the signal's name (matched in lower case). Only
/// suggested when the vocabulary has that signal.
pub(crate) const SIGNAL_SYNONYMS: &[(&[&str], &str)] = &[
    (
        &[
            "speed",
            "velocity",
            "ego_velocity",
            "ego_v",
            "ego_vel",
            "vehicle_speed",
            "car_speed",
        ],
        "ego_speed",
    ),
    (
        &[
            "acceleration",
            "accel",
            "acc",
            "ego_acceleration",
            "ego_acc",
            "ego_a",
        ],
        "ego_accel",
    ),
    (
        &[
            "heading",
            "yaw",
            "ego_yaw",
            "orientation",
            "ego_orientation",
            "theta",
        ],
        "ego_heading",
    ),
    (
        &[
            "steer",
            "steering",
            "steering_angle",
            "ego_steering",
            "delta",
        ],
        "ego_steer",
    ),
    // What a person calls the distance to another road user is the gap between the bodies;
    // the older names of the paper's reference-point distance point to it by name.
    (
        &[
            "distance",
            "dist",
            "separation",
            "body_distance",
            "min_distance",
            "distance_to_agent",
        ],
        "clearance",
    ),
    (
        &[
            "vru_distance",
            "vru_dist",
            "distance_to_vru",
            "cyclist_distance",
            "distance_to_cyclist",
            "reference_distance",
        ],
        "ref_distance",
    ),
    (&["vru_gap", "reference_gap"], "ref_gap"),
    (
        &[
            "vru_velocity",
            "vru_v",
            "vru_speed",
            "cyclist_speed",
            "cyclist_velocity",
            "other_speed",
        ],
        "agent_speed",
    ),
    (
        &["longitudinal_gap", "bumper_gap", "vru_longitudinal_gap"],
        "gap",
    ),
    (
        &[
            "lateral_distance",
            "vru_lateral",
            "vru_lateral_distance",
            "passing_distance",
            "side_distance",
        ],
        "lateral_clearance",
    ),
    (
        &[
            "behind_vru",
            "behind_cyclist",
            "ego_behind_vru",
            "is_following",
        ],
        "following",
    ),
    (&["time_to_collision", "time_to_contact", "ttc_s"], "ttc"),
    (
        &["closing_speed", "relative_velocity", "rel_speed"],
        "relative_speed",
    ),
    (&["jerk", "ego_j"], "ego_jerk"),
    (
        &["lateral_acceleration", "lat_accel", "lateral_accel"],
        "ego_lateral_accel",
    ),
    (&["yaw_rate", "turn_rate"], "ego_yaw_rate"),
    (&["lane", "lane_number", "current_lane"], "lane_index"),
    (
        &["speeding", "over_limit", "over_speed"],
        "speed_over_limit",
    ),
    (
        &[
            "offset",
            "lane_offset",
            "lateral",
            "d_veh",
            "ego_lateral_offset",
        ],
        "lateral_offset",
    ),
    (
        &["in_oncoming", "oncoming_lane", "ego_in_oncoming_lane"],
        "in_oncoming_lane",
    ),
    (
        &["goal", "goal_dist", "distance_to_goal", "dist_to_goal"],
        "goal_distance",
    ),
    (&["time", "sim_time", "t_s", "elapsed"], "t"),
];

/// The signal `word` is a common name for.
pub(crate) fn signal_synonym(word: &str) -> Option<&'static str> {
    let lower = word.to_ascii_lowercase();
    SIGNAL_SYNONYMS
        .iter()
        .find(|(words, _)| words.contains(&lower.as_str()))
        .map(|(_, signal)| *signal)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn synonyms_name_signals_of_the_vocabulary() {
        let vocab = crate::Vocabulary::standard();
        for (words, signal) in SIGNAL_SYNONYMS {
            assert!(vocab.id(signal).is_some(), "{signal} is not a signal");
            for w in *words {
                assert!(vocab.id(w).is_none(), "{w} is itself a signal");
                assert_eq!(w.to_ascii_lowercase(), *w);
            }
        }
        assert_eq!(signal_synonym("Velocity"), Some("ego_speed"));
        assert_eq!(signal_synonym("heading"), Some("ego_heading"));
    }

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
