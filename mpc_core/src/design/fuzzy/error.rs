//! Why a fuzzy design was refused.

use crate::design::condense::DesignError;

/// Why a fuzzy design was refused. Each variant names the field or the model.
#[derive(Clone, Debug, PartialEq)]
pub enum FuzzyDesignError {
    /// `centres` has the wrong number of entries.
    CentreCount {
        /// Models requested.
        expected: usize,
        /// Centres given.
        got: usize,
    },
    /// A centre lies outside the input range (or is not finite).
    CentreOutOfRange {
        /// Index into `centres`.
        index: usize,
        /// Its value.
        value: f64,
        /// Input range.
        min: f64,
        /// Input range.
        max: f64,
    },
    /// The memberships are not a monotone partition (the rule broken is named).
    Membership(String),
    /// `I − Aⱼ` is singular, so the local gain of eq 47 does not exist.
    SingularGain {
        /// Model index j.
        model: usize,
        /// Smallest singular value of `I − Aⱼ` relative to the largest.
        relative_singular_value: f64,
    },
    /// The output-tracking Hessian `H₀` of a model is not positive definite (its move penalty
    /// could vanish with its validity).
    TrackingHessianSingular {
        /// Model index j.
        model: usize,
        /// λmin of the scaled `H₀`.
        convexity: f64,
    },
    /// The condensing of one local model failed.
    Design {
        /// Model index j.
        model: usize,
        /// The error.
        error: DesignError,
    },
    /// Any other bad field (named in the text).
    Invalid(String),
}

impl core::fmt::Display for FuzzyDesignError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::CentreCount { expected, got } => {
                write!(
                    f,
                    "centres: need {expected} entries (one per model), got {got}"
                )
            }
            Self::CentreOutOfRange {
                index,
                value,
                min,
                max,
            } => write!(
                f,
                "centres[{index}] = {value} lies outside the input range [{min}, {max}]"
            ),
            Self::Membership(s) => write!(f, "memberships: {s}"),
            Self::SingularGain {
                model,
                relative_singular_value,
            } => write!(
                f,
                "model {model}: I − A is singular (σmin/σmax = {relative_singular_value:e}), so \
                 gain = C (I − A)⁻¹ B (eq 47) is undefined"
            ),
            Self::TrackingHessianSingular { model, convexity } => write!(
                f,
                "model {model}: the tracking Hessian H₀ is not positive definite (λmin = \
                 {convexity:e}); need prediction_horizon ≥ control_horizon and C B ≠ 0"
            ),
            Self::Design { model, error } => write!(f, "model {model}: {error}"),
            Self::Invalid(s) => write!(f, "{s}"),
        }
    }
}

impl std::error::Error for FuzzyDesignError {}
