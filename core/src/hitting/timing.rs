//! When to commit to a stroke (thesis ch. 5.6). T, the time from the
//! commit to the crossing, is the riskiness of a hit: a longer T gives the arm an easier
//! stroke but asks the EKF for a longer open-loop prediction, with a larger covariance.
//! The policy has T in its state, so any T in the range it learnt on serves; this
//! chooses it per ball.

use serde::{Deserialize, Serialize};

use crate::ball::throw::Interval;

/// When a ball's hit is (the T of its state s).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Timing {
    /// T drawn per ball, uniformly from the horizon range (as the policy learnt).
    Drawn,
    /// The same T for every ball.
    Fixed {
        /// T, s.
        horizon: f64,
    },
    /// As early as the prediction allows: the first moment inside the horizon range at
    /// which the predicted crossing's standard deviation (the larger of y and z) is at
    /// most `sigma`, m; the range's short end if it never is.
    Confident {
        /// The predicted crossing's standard deviation to wait for, m.
        sigma: f64,
    },
}

impl Timing {
    /// Whether to commit with `to_go` s left to the predicted crossing, `drawn` being
    /// this ball's draw from `range` (used by `Drawn` only) and `crossing_sigma` the
    /// prediction's standard deviation in the plane (asked for only when it decides).
    pub fn commit_now(
        &self,
        range: Interval,
        drawn: f64,
        to_go: f64,
        crossing_sigma: impl FnOnce() -> f64,
    ) -> bool {
        match *self {
            Timing::Drawn => to_go <= drawn,
            Timing::Fixed { horizon } => to_go <= horizon,
            Timing::Confident { sigma } => {
                to_go <= range[1] && (to_go <= range[0] || crossing_sigma() <= sigma)
            }
        }
    }

    /// Refuses a fixed T outside `range` (the policy never learnt it) and a σ that is not
    /// positive; `key` names the setting.
    pub fn validate(&self, key: &str, range: Interval) -> crate::check::Checked {
        match *self {
            Timing::Drawn => Ok(()),
            Timing::Fixed { horizon } => crate::check::within(
                &format!("{key}.horizon"),
                horizon,
                range[0]..=range[1],
                "s (the range of T the policy learnt)",
            ),
            Timing::Confident { sigma } => {
                crate::check::positive(&format!("{key}.sigma"), sigma, 1.0, "m")
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The first moment `timing` commits at, on a track that closes in from 1 s in
    /// 10 ms steps with the prediction's σ falling linearly in the time to go.
    fn commit_time(timing: Timing, sigma_per_second: f64) -> f64 {
        let range = [0.6, 0.7];
        (0..=100)
            .map(|k| 1.0 - 0.01 * k as f64)
            .find(|&to_go| timing.commit_now(range, 0.65, to_go, || sigma_per_second * to_go))
            .unwrap_or(f64::NAN)
    }

    #[test]
    fn confident_timing_commits_as_early_as_the_sigma_allows_within_the_range() {
        let confident = Timing::Confident { sigma: 0.02 };
        // σ = 0.02 at to_go = 0.8 s: allowed from there, but not before the range.
        assert!((commit_time(confident, 0.025) - 0.7).abs() < 1e-9);
        // σ = 0.02 at to_go = 0.64 s: commits there, inside the range.
        assert!((commit_time(confident, 0.02 / 0.64) - 0.64).abs() < 1e-9);
        // Never that precise: the short end.
        assert!((commit_time(confident, 1.0) - 0.6).abs() < 1e-9);
        assert!((commit_time(Timing::Drawn, 1.0) - 0.65).abs() < 1e-9);
        assert!((commit_time(Timing::Fixed { horizon: 0.7 }, 1.0) - 0.7).abs() < 1e-9);
    }

    #[test]
    fn timings_outside_what_the_policy_learnt_are_refused() {
        let range = [0.6, 0.7];
        assert!(
            Timing::Fixed { horizon: 0.5 }
                .validate("timing", range)
                .is_err()
        );
        assert!(
            Timing::Fixed { horizon: 0.65 }
                .validate("timing", range)
                .is_ok()
        );
        assert!(
            Timing::Confident { sigma: 0.0 }
                .validate("timing", range)
                .is_err()
        );
    }
}
