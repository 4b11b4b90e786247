//! The algorithms as configuration: what a CLI flag or a TOML table names.

use serde::{Deserialize, Serialize};

use super::{
    NaturalPolicyGradient, PolicyGradient, PolicyUpdate, Ppo, Reps, RewardWeightedRegression,
    Surrogate,
};

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Algorithm {
    Pg {
        learning_rate: f64,
    },
    Npg {
        kl_bound: f64,
        damping: f64,
    },
    Ppo {
        surrogate: Surrogate,
        epochs: usize,
        learning_rate: f64,
    },
    Reps {
        epsilon: f64,
        min_sigma: f64,
        ridge: f64,
    },
    /// Weighted ML with the objective's utility as weights (risk-averse for γ > 0).
    Rwr {
        min_sigma: f64,
        ridge: f64,
    },
}

impl Algorithm {
    /// A fresh update rule (optimiser state, PPO's β) for one learning run.
    pub fn build(&self) -> Box<dyn PolicyUpdate> {
        match *self {
            Algorithm::Pg { learning_rate } => Box::new(PolicyGradient::new(learning_rate)),
            Algorithm::Npg { kl_bound, damping } => {
                Box::new(NaturalPolicyGradient { kl_bound, damping })
            }
            Algorithm::Ppo {
                surrogate,
                epochs,
                learning_rate,
            } => Box::new(Ppo::new(surrogate, epochs, learning_rate)),
            Algorithm::Reps {
                epsilon,
                min_sigma,
                ridge,
            } => Box::new(Reps {
                epsilon,
                min_sigma,
                ridge,
            }),
            Algorithm::Rwr { min_sigma, ridge } => {
                Box::new(RewardWeightedRegression { min_sigma, ridge })
            }
        }
    }

    pub fn name(&self) -> &'static str {
        match self {
            Algorithm::Pg { .. } => "pg",
            Algorithm::Npg { .. } => "npg",
            Algorithm::Ppo { .. } => "ppo",
            Algorithm::Reps { .. } => "reps",
            Algorithm::Rwr { .. } => "rwr",
        }
    }
}
