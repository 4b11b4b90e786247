//! The algorithms as configuration: what a CLI flag or a TOML table names.

use serde::{Deserialize, Serialize};

use super::{
    Baseline, ContextualReps, CostRegularizedKernelRegression, NaturalPolicyGradient,
    PolicyGradient, PolicyUpdate, Ppo, Reps, RewardWeightedRegression, Surrogate,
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
    /// REPS against a value baseline of the context, over the last `memory` batches.
    Creps {
        epsilon: f64,
        baseline: Baseline,
        memory: usize,
        min_sigma: f64,
        ridge: f64,
        /// Draws of θ per episode until the task admits it ([`super::Task::admissible`]).
        draws: usize,
    },
    /// Cost-regularised kernel regression over every episode so far (Kober et al. 2012).
    Crkr {
        temperature: f64,
        noise_sigma: f64,
        prior_sigma: f64,
        min_sigma: f64,
        /// Draws of θ per episode until the task admits it ([`super::Task::admissible`]).
        draws: usize,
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
            Algorithm::Creps {
                epsilon,
                baseline,
                memory,
                min_sigma,
                ridge,
                draws,
            } => Box::new(ContextualReps::new(
                epsilon, baseline, memory, min_sigma, ridge, draws,
            )),
            Algorithm::Crkr {
                temperature,
                noise_sigma,
                prior_sigma,
                min_sigma,
                draws,
            } => Box::new(
                CostRegularizedKernelRegression {
                    temperature,
                    noise_sigma,
                    prior_sigma,
                    min_sigma,
                    draws,
                }
                .start(),
            ),
        }
    }

    /// Refuses settings no run can use, naming the one at fault.
    pub fn validate(&self) -> Result<(), String> {
        let positive = |name: &str, v: f64| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(format!("{name} = {v}: want a finite value > 0"))
            }
        };
        match *self {
            Algorithm::Pg { learning_rate } => positive("learning_rate", learning_rate),
            Algorithm::Npg { kl_bound, damping } => {
                positive("kl_bound", kl_bound)?;
                positive("damping", damping)
            }
            Algorithm::Ppo {
                epochs,
                learning_rate,
                ..
            } => {
                if epochs == 0 {
                    return Err("epochs = 0: want at least 1".into());
                }
                positive("learning_rate", learning_rate)
            }
            Algorithm::Creps { memory: 0, .. } => Err("memory = 0: want at least 1 batch".into()),
            Algorithm::Creps { draws: 0, .. } | Algorithm::Crkr { draws: 0, .. } => {
                Err("draws = 0: want at least 1".into())
            }
            Algorithm::Reps {
                epsilon, min_sigma, ..
            }
            | Algorithm::Creps {
                epsilon, min_sigma, ..
            } => {
                positive("epsilon", epsilon)?;
                positive("min_sigma", min_sigma)
            }
            Algorithm::Rwr { min_sigma, .. } => positive("min_sigma", min_sigma),
            Algorithm::Crkr {
                temperature,
                noise_sigma,
                prior_sigma,
                min_sigma,
                ..
            } => {
                positive("temperature", temperature)?;
                positive("noise_sigma", noise_sigma)?;
                positive("prior_sigma", prior_sigma)?;
                positive("min_sigma", min_sigma)
            }
        }
    }

    /// The least exploration σ the rule keeps, if it keeps one.
    pub fn min_sigma(&self) -> Option<f64> {
        match *self {
            Algorithm::Reps { min_sigma, .. }
            | Algorithm::Rwr { min_sigma, .. }
            | Algorithm::Creps { min_sigma, .. }
            | Algorithm::Crkr { min_sigma, .. } => Some(min_sigma),
            Algorithm::Pg { .. } | Algorithm::Npg { .. } | Algorithm::Ppo { .. } => None,
        }
    }

    pub fn name(&self) -> &'static str {
        match self {
            Algorithm::Pg { .. } => "pg",
            Algorithm::Npg { .. } => "npg",
            Algorithm::Ppo { .. } => "ppo",
            Algorithm::Reps { .. } => "reps",
            Algorithm::Rwr { .. } => "rwr",
            Algorithm::Creps { .. } => "creps",
            Algorithm::Crkr { .. } => "crkr",
        }
    }
}
