//! First-order low-pass filters around a policy, the "just filter it" baselines that smoothing
//! methods are measured against (docs/algorithms.md): y_t = β·y_{t−1} + (1 − β)·x_t, the discrete
//! exponential moving average, i.e. a first-order low-pass with time constant −1/ln β steps.
//!
//! - the action filter smooths the policy's output before the task sees it,
//!   a_t = β·a_{t−1} + (1 − β)·π(o_t);
//! - the observation filter smooths what the policy reads, ō_t = β·ō_{t−1} + (1 − β)·o_t,
//!   after the observation noise.
//!
//! Each starts an episode from its first input (y_0 = x_0), so the first action is the policy's
//! own rather than a pull toward zero. β = 0 passes the input through; β must be below 1 (β = 1
//! would hold the first value forever).

/// One filter over vectors, reset at every episode start.
#[derive(Debug, Clone)]
pub struct LowPass {
    beta: f64,
    prev: Option<Vec<f64>>,
}

/// A filter's β is in [0, 1); the error names the flag or key `what`.
pub fn check_beta(what: &str, beta: f64) -> Result<(), String> {
    if !(0.0..1.0).contains(&beta) {
        return Err(format!(
            "{what} must be in [0, 1) (got {beta}): 0 passes the input through, values near 1 smooth the most"
        ));
    }
    Ok(())
}

impl LowPass {
    pub fn new(beta: f64) -> Self {
        LowPass { beta, prev: None }
    }

    pub fn beta(&self) -> f64 {
        self.beta
    }

    /// Episode start: the next input passes through unchanged.
    pub fn reset(&mut self) {
        self.prev = None;
    }

    /// [`LowPass::apply`] on the first `n` entries of `x` (the sensor part of an observation);
    /// the rest (a clean tail, such as the task's previous filtered action) passes unchanged:
    /// it carries no noise, and a filter would only delay it.
    pub fn apply_head(&mut self, x: &[f64], n: usize) -> Vec<f64> {
        let n = n.min(x.len());
        let mut y = self.apply(&x[..n]);
        y.extend_from_slice(&x[n..]);
        y
    }

    /// [`LowPass::peek`] on the first `n` entries of `x`, as [`LowPass::apply_head`].
    pub fn peek_head(&self, x: &[f64], n: usize) -> Vec<f64> {
        let n = n.min(x.len());
        let mut y = self.peek(&x[..n]);
        y.extend_from_slice(&x[n..]);
        y
    }

    /// The output for input `x` without advancing the filter.
    pub fn peek(&self, x: &[f64]) -> Vec<f64> {
        match &self.prev {
            Some(p) if p.len() == x.len() => p
                .iter()
                .zip(x)
                .map(|(&p, &x)| self.beta * p + (1.0 - self.beta) * x)
                .collect(),
            _ => x.to_vec(),
        }
    }

    /// Filter `x` and remember the output.
    pub fn apply(&mut self, x: &[f64]) -> Vec<f64> {
        let y = self.peek(x);
        self.prev = Some(y.clone());
        y
    }
}

/// Filters applied around a trained policy at deployment only (evaluation); None: no filter.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DeployFilters {
    /// β of the action filter.
    pub action: Option<f64>,
    /// β of the observation filter.
    pub obs: Option<f64>,
}

impl DeployFilters {
    pub fn validate(&self) -> Result<(), String> {
        if let Some(b) = self.action {
            check_beta("--action-filter", b)?;
        }
        if let Some(b) = self.obs {
            check_beta("--obs-filter", b)?;
        }
        Ok(())
    }

    pub fn is_empty(&self) -> bool {
        self.action.is_none() && self.obs.is_none()
    }

    /// The part of a results folder's name that says which filters ran: `-afilter0.5`,
    /// `-ofilter0.3`, both, or nothing.
    pub fn suffix(&self) -> String {
        let mut s = String::new();
        if let Some(b) = self.action {
            s.push_str(&format!("-afilter{b}"));
        }
        if let Some(b) = self.obs {
            s.push_str(&format!("-ofilter{b}"));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn low_pass_matches_hand_computed_values() {
        let mut f = LowPass::new(0.75);
        assert_eq!(f.apply(&[4.0, -8.0]), vec![4.0, -8.0]);
        // 0.75·4 + 0.25·0 = 3, 0.75·(−8) + 0.25·8 = −4
        assert_eq!(f.peek(&[0.0, 8.0]), vec![3.0, -4.0]);
        assert_eq!(f.apply(&[0.0, 8.0]), vec![3.0, -4.0]);
        // 0.75·3 + 0.25·1 = 2.5, 0.75·(−4) + 0.25·0 = −3
        assert_eq!(f.apply(&[1.0, 0.0]), vec![2.5, -3.0]);
        f.reset();
        assert_eq!(f.apply(&[1.0, 2.0]), vec![1.0, 2.0]);
        let mut through = LowPass::new(0.0);
        through.apply(&[5.0]);
        assert_eq!(through.apply(&[-1.0]), vec![-1.0]);
    }

    #[test]
    fn beta_outside_unit_interval_is_refused() {
        for b in [-0.1, 1.0, 1.5, f64::NAN] {
            let e = check_beta("--action-filter", b).unwrap_err();
            assert!(e.starts_with("--action-filter must be in [0, 1)"), "{e}");
        }
        assert!(check_beta("x", 0.0).is_ok() && check_beta("x", 0.99).is_ok());
        let f = DeployFilters {
            action: Some(0.5),
            obs: Some(0.25),
        };
        assert_eq!(f.suffix(), "-afilter0.5-ofilter0.25");
        assert!(DeployFilters::default().suffix().is_empty());
    }
}
