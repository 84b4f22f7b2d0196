//! The paper's misalignment test (eq. 8), `R_i < τ_i`: the only place it is written.

/// Whether a stakeholder with `score` is misaligned against its `threshold`. A score that is
/// not a number counts as misaligned: a score that cannot be computed is not "fine".
pub fn is_misaligned(score: f64, threshold: f64) -> bool {
    score.is_nan() || score < threshold
}
