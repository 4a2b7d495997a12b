//! Triangular memberships over the scheduling variable: the partition of unity (eq 39) the
//! runtime's validities come from.

use super::FuzzyDesignError;

/// Triangular memberships over the scheduling variable (left foot, peak, right foot per model).
#[derive(Clone, Debug, PartialEq)]
pub struct Memberships {
    /// Left feet (= peak for the left shoulder).
    pub left: Vec<f64>,
    /// Peaks, strictly increasing.
    pub peak: Vec<f64>,
    /// Right feet (= peak for the right shoulder).
    pub right: Vec<f64>,
}

impl Memberships {
    /// The standard partition of unity on sorted `peaks`: feet at the neighbouring peaks,
    /// shoulders at both ends.
    ///
    /// # Errors
    /// [`FuzzyDesignError::Membership`] if the peaks are not finite and strictly increasing.
    pub fn partition(peaks: &[f64]) -> Result<Self, FuzzyDesignError> {
        let m = peaks.len();
        let s = Self {
            left: (0..m).map(|j| peaks[j.saturating_sub(1)]).collect(),
            peak: peaks.to_vec(),
            right: (0..m)
                .map(|j| peaks[(j + 1).min(m.saturating_sub(1))])
                .collect(),
        };
        s.check()?;
        Ok(s)
    }

    /// Checks the partition rules of [`crate::fuzzy::check_memberships`] and says which model
    /// breaks them.
    ///
    /// # Errors
    /// [`FuzzyDesignError::Membership`] naming the model.
    pub fn check(&self) -> Result<(), FuzzyDesignError> {
        let m = self.peak.len();
        if m == 0 || self.left.len() != m || self.right.len() != m {
            return Err(FuzzyDesignError::Membership(
                "left, peak and right need one entry per model".into(),
            ));
        }
        for j in 0..m {
            if let Err(e) = crate::fuzzy::check_memberships(
                &self.left[j.saturating_sub(1)..=j],
                &self.peak[j.saturating_sub(1)..=j],
                &self.right[j.saturating_sub(1)..=j],
            ) {
                return Err(FuzzyDesignError::Membership(format!(
                    "model {j} (left {}, peak {}, right {}): {e}",
                    self.left[j], self.peak[j], self.right[j]
                )));
            }
        }
        Ok(())
    }

    /// Normalised validities at `phi` (host convenience over [`crate::fuzzy::validities`]).
    pub fn validities(&self, phi: f64) -> Vec<f64> {
        let mut out = vec![0.0; self.peak.len()];
        crate::fuzzy::validities(phi, &self.left, &self.peak, &self.right, &mut out);
        out
    }
}
