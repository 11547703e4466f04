//! Huber M-estimation by iteratively reweighted least squares, started from a RANSAC model.
//!
//! The pruning paper (Booij et al.) and the hierarchical-map paper (Zivkovic et al.) fit the 8-point
//! fundamental matrix with a Huber M-estimator; RANSAC provides the start and the residual scale.

use topomap_traits::{Correspondences, MinimalSolver};

use crate::{RobustError, sigma::MAD_TO_SIGMA, sigma::median_in_place};

/// Huber's tuning constant for 95 % efficiency under Gaussian noise.
pub const HUBER_K: f64 = 1.345;

/// Parameters of [`irls_huber`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HuberParams {
    /// Tuning constant in multiples of the scale (default [`HUBER_K`]).
    pub k: f64,
    /// IRLS iterations (default 8).
    pub iterations: usize,
    /// Points with residual above `cutoff · threshold` get weight 0 (gross outliers; default 3).
    pub cutoff: f64,
}

impl Default for HuberParams {
    fn default() -> Self {
        HuberParams {
            k: HUBER_K,
            iterations: 8,
            cutoff: 3.0,
        }
    }
}

impl HuberParams {
    /// Rejects non-positive or non-finite constants.
    pub fn check(&self) -> Result<(), RobustError> {
        if !(self.k.is_finite() && self.k > 0.0 && self.cutoff.is_finite() && self.cutoff > 0.0) {
            return Err(RobustError::InvalidParameter(format!(
                "Huber k and cutoff must be positive, got k = {}, cutoff = {}",
                self.k, self.cutoff
            )));
        }
        Ok(())
    }
}

/// Huber loss of a residual `r` (not squared) at scale `c = k·σ`.
pub fn huber_loss(r: f64, c: f64) -> f64 {
    let a = r.abs();
    if a <= c {
        0.5 * a * a
    } else {
        c * (a - 0.5 * c)
    }
}

/// Huber IRLS from `start`: weights `w = min(1, c/|r|)` with `c = k · σ`, σ the MAD scale of the
/// residuals within the cutoff, and weighted non-minimal refits ([`MinimalSolver::refit`]).
/// A refit is accepted only when it lowers the total Huber cost; the result is never worse than
/// `start` under that cost.
///
/// `threshold` is the inlier threshold in solver units (not squared). Cost: `iterations` refits and
/// residual passes, O(n) memory.
pub fn irls_huber<S: MinimalSolver>(
    solver: &S,
    data: &Correspondences,
    start: &S::Model,
    threshold: f64,
    params: &HuberParams,
) -> S::Model {
    let n = data.len();
    let cut = params.cutoff * threshold;
    let mut model = start.clone();
    let mut r2 = vec![0.0; n];
    solver.residuals(&model, data, &mut r2);
    let cost = |r2: &[f64], c: f64| -> f64 {
        r2.iter()
            .map(|&x| {
                let r = x.sqrt();
                if r <= cut {
                    huber_loss(r, c)
                } else {
                    huber_loss(cut, c)
                }
            })
            .sum()
    };
    let mut refits = Vec::new();
    let mut trial = vec![0.0; n];
    for _ in 0..params.iterations {
        let mut within: Vec<f64> = r2
            .iter()
            .filter(|x| x.is_finite() && x.sqrt() <= cut)
            .map(|x| x.sqrt())
            .collect();
        let Some(mad) = median_in_place(&mut within) else {
            break;
        };
        // Floor the scale so that a perfect fit does not divide by zero.
        let sigma = (MAD_TO_SIGMA * mad).max(1e-6 * threshold);
        let c = params.k * sigma;
        let mut indices = Vec::new();
        let mut weights = Vec::new();
        for (i, &x) in r2.iter().enumerate() {
            let r = x.sqrt();
            if r <= cut {
                indices.push(i);
                weights.push(if r <= c { 1.0 } else { c / r });
            }
        }
        if indices.len() <= S::SAMPLE_SIZE {
            break;
        }
        refits.clear();
        solver.refit(data, &indices, Some(&weights), &model, &mut refits);
        let before = cost(&r2, c);
        let mut accepted = false;
        for m in refits.drain(..) {
            solver.residuals(&m, data, &mut trial);
            let after = cost(&trial, c);
            if after < before * (1.0 - 1e-12) {
                model = m;
                std::mem::swap(&mut r2, &mut trial);
                accepted = true;
                break;
            }
        }
        if !accepted {
            break;
        }
    }
    model
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn huber_is_quadratic_then_linear() {
        assert_eq!(huber_loss(1.0, 2.0), 0.5);
        assert_eq!(huber_loss(-3.0, 2.0), 2.0 * (3.0 - 1.0));
        assert!(
            HuberParams {
                k: 0.0,
                ..Default::default()
            }
            .check()
            .is_err()
        );
    }
}
