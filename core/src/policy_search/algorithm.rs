//! The algorithms as configuration: what a CLI flag or a TOML table names.

use serde::{Deserialize, Serialize};

use super::rwr::utility_gamma;
use super::{
    ContextualReps, CostRegularizedKernelRegression, NaturalPolicyGradient, PolicyGradient,
    PolicyUpdate, Ppo, Reps, RewardWeightedRegression, Surrogate, UpdateError,
};
use crate::risk::Objective;

/// A policy-search algorithm and its settings (a learn config's `[ppo]`, `[reps]`, …).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Algorithm {
    /// The vanilla policy gradient (eq. 2.9).
    Pg {
        /// The step size.
        learning_rate: f64,
    },
    /// The natural policy gradient (eq. 2.14).
    Npg {
        /// The KL bound of a step.
        kl_bound: f64,
        /// Added to the Fisher matrix's diagonal, relative to its mean.
        damping: f64,
    },
    /// Proximal policy optimisation (eq. 2.21-2.22).
    Ppo {
        /// The clipped or the adaptive-KL surrogate.
        surrogate: Surrogate,
        /// Adam epochs per batch.
        epochs: usize,
        /// Adam's step size.
        learning_rate: f64,
    },
    /// Relative entropy policy search (eq. 2.17-2.20).
    Reps {
        /// The KL bound ε of an update.
        epsilon: f64,
        /// No σ goes below this.
        min_sigma: f64,
        /// Ridge of the weighted fit, relative to its largest diagonal entry.
        ridge: f64,
    },
    /// Weighted ML with the objective's utility as weights (risk-averse for γ > 0).
    Rwr {
        /// No σ goes below this.
        min_sigma: f64,
        /// Ridge of the weighted fit, relative to its largest diagonal entry.
        ridge: f64,
    },
    /// REPS against a value baseline of the context, over the last `memory` batches.
    Creps(ContextualReps),
    /// Cost-regularised kernel regression over every episode so far (Kober et al. 2012).
    Crkr(CostRegularizedKernelRegression),
}

impl Algorithm {
    /// A fresh update rule (optimiser state, PPO's β) for one learning run of
    /// `objective`, or why the rule cannot maximise it — before any episode is played:
    /// the gradient rules take any; the weighted-ML ones a utility of the return (neutral
    /// or exponential); contextual REPS and CrKR the mean only.
    pub fn build(&self, objective: Objective) -> Result<Box<dyn PolicyUpdate>, UpdateError> {
        if let Algorithm::Reps { .. } | Algorithm::Rwr { .. } = self {
            utility_gamma(&objective)?;
        }
        Ok(match *self {
            Algorithm::Pg { learning_rate } => {
                Box::new(PolicyGradient::new(learning_rate, objective))
            }
            Algorithm::Npg { kl_bound, damping } => Box::new(NaturalPolicyGradient {
                kl_bound,
                damping,
                objective,
            }),
            Algorithm::Ppo {
                surrogate,
                epochs,
                learning_rate,
            } => Box::new(Ppo::new(surrogate, epochs, learning_rate, objective)),
            Algorithm::Reps {
                epsilon,
                min_sigma,
                ridge,
            } => Box::new(Reps {
                epsilon,
                min_sigma,
                ridge,
                objective,
            }),
            Algorithm::Rwr { min_sigma, ridge } => Box::new(RewardWeightedRegression {
                min_sigma,
                ridge,
                objective,
            }),
            Algorithm::Creps(settings) => Box::new(settings.start(objective)?),
            Algorithm::Crkr(settings) => Box::new(settings.start(objective)?),
        })
    }

    /// Refuses settings no run can use, naming the one at fault (its key as in
    /// config/learn.toml, within the algorithm's section).
    pub fn validate(&self) -> crate::check::Checked {
        use crate::check::{Invalid, positive};
        let big = f64::MAX;
        let at_least_one = |key: &str, n: usize| {
            if n == 0 {
                Err(Invalid::new(key, n, "must be at least 1"))
            } else {
                Ok(())
            }
        };
        match *self {
            Algorithm::Pg { learning_rate } => positive("learning_rate", learning_rate, big, ""),
            Algorithm::Npg { kl_bound, damping } => {
                positive("kl_bound", kl_bound, big, "")?;
                positive("damping", damping, big, "")
            }
            Algorithm::Ppo {
                epochs,
                learning_rate,
                ..
            } => {
                at_least_one("epochs", epochs)?;
                positive("learning_rate", learning_rate, big, "")
            }
            Algorithm::Reps {
                epsilon, min_sigma, ..
            } => {
                positive("epsilon", epsilon, big, "")?;
                positive("min_sigma", min_sigma, big, "")
            }
            Algorithm::Creps(creps) => {
                at_least_one("memory", creps.memory)?;
                at_least_one("draws", creps.draws)?;
                positive("epsilon", creps.epsilon, big, "")?;
                positive("min_sigma", creps.min_sigma, big, "")
            }
            Algorithm::Rwr { min_sigma, .. } => positive("min_sigma", min_sigma, big, ""),
            Algorithm::Crkr(crkr) => {
                at_least_one("draws", crkr.draws)?;
                positive("temperature", crkr.temperature, big, "")?;
                positive("noise_sigma", crkr.noise_sigma, big, "")?;
                positive("prior_sigma", crkr.prior_sigma, big, "")?;
                positive("min_sigma", crkr.min_sigma, big, "")
            }
        }
    }

    /// The least exploration σ the rule keeps, if it keeps one.
    pub fn min_sigma(&self) -> Option<f64> {
        match *self {
            Algorithm::Reps { min_sigma, .. } | Algorithm::Rwr { min_sigma, .. } => Some(min_sigma),
            Algorithm::Creps(creps) => Some(creps.min_sigma),
            Algorithm::Crkr(crkr) => Some(crkr.min_sigma),
            Algorithm::Pg { .. } | Algorithm::Npg { .. } | Algorithm::Ppo { .. } => None,
        }
    }

    /// The algorithm's name in a learn config (`pg`, `ppo`, …).
    pub fn name(&self) -> &'static str {
        match self {
            Algorithm::Pg { .. } => "pg",
            Algorithm::Npg { .. } => "npg",
            Algorithm::Ppo { .. } => "ppo",
            Algorithm::Reps { .. } => "reps",
            Algorithm::Rwr { .. } => "rwr",
            Algorithm::Creps(_) => "creps",
            Algorithm::Crkr(_) => "crkr",
        }
    }
}
