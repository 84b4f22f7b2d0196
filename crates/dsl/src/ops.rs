//! The meaning of every operation, in one place: constant folding at compile time and the
//! evaluator at run time both call these, so a folded constant is exactly what evaluation
//! would have produced.
//!
//! NaN ("not provided") propagates through arithmetic, every function and `decay`; comparisons with NaN are false (IEEE 754), so conditions read a missing value as
//! "does not hold". Booleans are exactly 0.0 or 1.0.

use crate::ast::{ArithOp, CmpOp};

#[inline]
pub(crate) fn arith(op: ArithOp, a: f64, b: f64) -> f64 {
    match op {
        ArithOp::Add => a + b,
        ArithOp::Sub => a - b,
        ArithOp::Mul => a * b,
        ArithOp::Div => a / b,
    }
}

#[inline]
pub(crate) fn bool_f(b: bool) -> f64 {
    if b { 1.0 } else { 0.0 }
}

#[inline]
pub(crate) fn compare(op: CmpOp, a: f64, b: f64) -> f64 {
    bool_f(match op {
        CmpOp::Lt => a < b,
        CmpOp::Le => a <= b,
        CmpOp::Gt => a > b,
        CmpOp::Ge => a >= b,
        CmpOp::Eq => a == b,
        CmpOp::Ne => a != b,
    })
}

/// A bool signal as provided by the world: true iff at least 0.5; NaN reads as false.
#[inline]
pub(crate) fn truthy(v: f64) -> f64 {
    bool_f(v >= 0.5)
}

#[inline]
pub(crate) fn not(a: f64) -> f64 {
    bool_f(a == 0.0)
}

#[inline]
pub(crate) fn and(a: f64, b: f64) -> f64 {
    bool_f(a != 0.0 && b != 0.0)
}

#[inline]
pub(crate) fn or(a: f64, b: f64) -> f64 {
    bool_f(a != 0.0 || b != 0.0)
}

#[inline]
pub(crate) fn select(c: f64, a: f64, b: f64) -> f64 {
    if c != 0.0 { a } else { b }
}

/// `min` that propagates NaN (std's `f64::min` would drop it and hide a missing signal).
#[inline]
pub(crate) fn min(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else if a <= b {
        a
    } else {
        b
    }
}

#[inline]
pub(crate) fn max(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else if a >= b {
        a
    } else {
        b
    }
}

/// `clamp(x, lo, hi)`: NaN stays NaN; when `lo > hi` the lower bound wins (no panic, unlike
/// `f64::clamp`).
#[inline]
pub(crate) fn clamp(x: f64, lo: f64, hi: f64) -> f64 {
    if x.is_nan() || lo.is_nan() || hi.is_nan() {
        f64::NAN
    } else {
        // max(lo, min(x, hi))
        let m = if x > hi { hi } else { x };
        if m < lo { lo } else { m }
    }
}

/// The paper's piecewise exponential: 1 while `x` is on the acceptable side of `threshold`
/// (at or below it for `above`, at or above it for `below`), `exp(-rate * excess)` beyond.
#[inline]
pub(crate) fn decay(below: bool, x: f64, threshold: f64, rate: f64) -> f64 {
    let excess = if below { threshold - x } else { x - threshold };
    if excess > 0.0 {
        (-rate * excess).exp()
    } else if excess <= 0.0 {
        1.0
    } else {
        // NaN input: stay NaN so the term is treated as unknown (and clamped to 0).
        f64::NAN
    }
}

/// `x^p`, except that a missing `x` stays missing (`f64::powf` gives 1 for NaN^0).
#[inline]
pub(crate) fn pow(x: f64, p: f64) -> f64 {
    if x.is_nan() { f64::NAN } else { x.powf(p) }
}

/// The logistic function 1 / (1 + e^-x): in (0, 1) for finite x, 0 and 1 at -∞ and ∞
/// (e^-x overflows to ∞ and 1/∞ is 0, so no NaN for large inputs), exactly 0.5 at 0.
#[inline]
pub(crate) fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// Scores and terms as published: [0, 1], NaN → 0 (a missing input never looks acceptable).
#[inline]
pub(crate) fn clamp01(v: f64) -> f64 {
    if v >= 1.0 {
        1.0
    } else if v > 0.0 {
        v
    } else {
        // Negative, zero or NaN.
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decay_both_directions_and_boundary() {
        // Above: t = 11.78 s past 10 s at 0.2 /s → e^{-0.356}; tolerance 1e-12.
        assert!((decay(false, 11.78, 10.0, 0.2) - (-0.356f64).exp()).abs() < 1e-12);
        assert_eq!(decay(false, 10.0, 10.0, 0.2), 1.0);
        assert_eq!(decay(false, 3.0, 10.0, 0.2), 1.0);
        // Below: d = 6 m under 8 m at 0.2 /m → e^{-0.4}.
        assert!((decay(true, 6.0, 8.0, 0.2) - (-0.4f64).exp()).abs() < 1e-12);
        assert_eq!(decay(true, 9.0, 8.0, 0.2), 1.0);
        assert!(decay(true, f64::NAN, 8.0, 0.2).is_nan());
    }

    #[test]
    fn nan_is_never_hidden() {
        assert!(min(f64::NAN, 1.0).is_nan());
        assert!(max(1.0, f64::NAN).is_nan());
        assert!(clamp(f64::NAN, 0.0, 1.0).is_nan());
        assert_eq!(clamp(5.0, 2.0, 1.0), 2.0);
        assert_eq!(clamp01(f64::NAN), 0.0);
        assert_eq!(clamp01(-3.0), 0.0);
        assert_eq!(clamp01(7.0), 1.0);
        assert_eq!(clamp01(f64::INFINITY), 1.0);
        assert_eq!(truthy(f64::NAN), 0.0);
        assert_eq!(compare(CmpOp::Lt, f64::NAN, 1.0), 0.0);
    }
}
