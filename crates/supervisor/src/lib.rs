//! The supervisor proper: a step's signals -> every stakeholder's reasons -> the trigger ->
//! who is to blame -> the explanation. Knows the stakeholder language and nothing else: no
//! simulator, planner or tracker (the closed loop that hosts it is `reasonable-episode`).
//! Synchronous, deterministic, no I/O, no clock.
//!
//! [`Supervisor`] is the one decision path; [`explain`] answers "why (not)?" at a recorded
//! step through the same reasons and rule.

pub mod explain;
pub mod explanation;
mod reasons;
mod rule;
mod supervisor;
pub mod trigger;

pub use rule::is_misaligned;
pub use supervisor::{Mode, Supervisor, Verdict};

/// The paper's three stakeholder files, for the tests (the closed loop embeds the same files
/// for the binary).
#[cfg(test)]
mod paper {
    use reasonable_base::text::Source;

    pub(crate) fn stakeholder_sources() -> Vec<Source> {
        [
            (
                "stakeholders/policymaker.reasons",
                include_str!("../../../stakeholders/policymaker.reasons"),
            ),
            (
                "stakeholders/cyclist.reasons",
                include_str!("../../../stakeholders/cyclist.reasons"),
            ),
            (
                "stakeholders/driver.reasons",
                include_str!("../../../stakeholders/driver.reasons"),
            ),
        ]
        .into_iter()
        .map(|(name, text)| Source::new(name, text))
        .collect()
    }
}
