//! config/learn.toml: the learning task's settings, the initial policy, each algorithm's
//! step sizes, and the files the world comes from. The throws, the ball and the racket
//! are read from the sim's own config, so the learner trains on the launcher's throws.

use std::path::{Path, PathBuf};

use anyhow::anyhow;
use rally_core::check::{self, Checked, Invalid, Validate};
use rally_core::hitting::{CostKind, HittingWorld, TaskConfig};
use rally_core::policy_search::{
    Algorithm, Baseline, ContextualReps, CostRegularizedKernelRegression, Surrogate,
};
use rally_core::scene::SimConfig;
use serde::{Deserialize, Serialize};

use rally_program::failure::Failure;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LearnConfig {
    pub task: TaskConfig,
    pub policy: PolicyConfig,
    pub ppo: Algorithm,
    pub reps: Algorithm,
    pub npg: Algorithm,
    pub pg: Algorithm,
    pub creps: Algorithm,
    pub crkr: Algorithm,
    pub files: Files,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PolicyConfig {
    /// The initial exploration σ of every θ component (θ lives in sigmoid space: θ = 0
    /// is the ProMP's mean at the hit, ±2 spans most of its ±`WIDTH` σ).
    pub sigma: f64,
    /// No σ goes below this.
    pub min_sigma: f64,
    /// Where θ's mean starts.
    pub start: Start,
    /// States of the task the contact-aware prior (`start = "model"`) is fitted on: its
    /// planning, one contact-aware solve per state, is most of a fit's time.
    pub model_states: usize,
}

/// A learner's first policy mean.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Start {
    /// The contact-aware prior's θ, fitted on the policy's features over the task's
    /// states: the stroke the physics says returns each ball to τ_des.
    Model,
    /// θ = 0 in every state: the ProMP's mean at the hit (the thesis's start).
    PrompMean,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Files {
    pub urdf: PathBuf,
    pub promp: PathBuf,
    /// The sim's config: throws, ball, racket, gravity and the arm's mount.
    pub sim: PathBuf,
}

impl Default for LearnConfig {
    fn default() -> Self {
        Self {
            task: TaskConfig::default(),
            policy: PolicyConfig::default(),
            ppo: Algorithm::Ppo {
                surrogate: Surrogate::Clipped { epsilon: 0.2 },
                epochs: 10,
                // Adam moves every weight by about its step, so the mean Mᵀφ moves by
                // up to features × step: 3e-3 suits 50 features, 1.5e-4 the thesis's 800
                // (at 3e-4 the batch KL reached 1–8 nats and two of three seeds
                // collapsed late in the run).
                learning_rate: 0.00015,
            },
            reps: Algorithm::Reps {
                epsilon: 0.5,
                min_sigma: 0.01,
                ridge: 1e-6,
            },
            npg: Algorithm::Npg {
                kl_bound: 0.05,
                damping: 1e-3,
            },
            pg: Algorithm::Pg {
                learning_rate: 0.01,
            },
            creps: Algorithm::Creps(ContextualReps {
                epsilon: 2.0,
                baseline: Baseline::Quadratic,
                memory: 20,
                min_sigma: 0.2,
                ridge: 1e-3,
                draws: 10,
            }),
            crkr: Algorithm::Crkr(CostRegularizedKernelRegression {
                temperature: 5.0,
                noise_sigma: 0.02,
                prior_sigma: 1.0,
                min_sigma: 0.3,
                draws: 10,
            }),
            files: Files::default(),
        }
    }
}

impl Default for PolicyConfig {
    fn default() -> Self {
        Self {
            sigma: 0.2,
            min_sigma: 0.01,
            start: Start::Model,
            model_states: 12000,
        }
    }
}

impl Default for Files {
    /// The shipped files, relative to config/ (where config/learn.toml is).
    fn default() -> Self {
        Self {
            urdf: "wam7.urdf".into(),
            promp: "promp.json".into(),
            sim: "sim.toml".into(),
        }
    }
}

impl Files {
    /// Relative paths made relative to `folder` (the config file's).
    fn resolve(&mut self, folder: &Path) {
        for path in [&mut self.urdf, &mut self.promp, &mut self.sim] {
            if path.is_relative() {
                *path = folder.join(&*path);
            }
        }
    }
}

impl Validate for LearnConfig {
    fn validate(&self) -> Checked {
        self.task.validate().map_err(|e| e.within("task"))?;
        let PolicyConfig {
            sigma,
            min_sigma,
            model_states,
            ..
        } = self.policy;
        check::positive("policy.sigma", sigma, 100.0, "")?;
        check::within(
            "policy.min_sigma",
            min_sigma,
            f64::MIN_POSITIVE..=sigma,
            "(up to policy.sigma)",
        )?;
        // Fewer than a few hundred states leave most of the features unfitted; more than
        // a million is hours of planning.
        check::within(
            "policy.model_states",
            model_states as f64,
            200.0..=1e6,
            "states",
        )?;
        for (name, algorithm) in [
            ("ppo", &self.ppo),
            ("reps", &self.reps),
            ("npg", &self.npg),
            ("pg", &self.pg),
            ("creps", &self.creps),
            ("crkr", &self.crkr),
        ] {
            if algorithm.name() != name {
                return Err(Invalid::new(
                    format!("{name}.kind"),
                    algorithm.name(),
                    format!("must be \"{name}\""),
                ));
            }
            algorithm.validate().map_err(|e| e.within(name))?;
        }
        Ok(())
    }
}

impl LearnConfig {
    /// The config in `path` (every key not in it keeps its default; its `[files]` relative
    /// to its folder), or every default when there is none.
    pub fn load(path: Option<&Path>) -> Result<Self, Failure> {
        let Some(path) = path else {
            let mut config = Self::default();
            config.files.resolve(Path::new("config"));
            return Ok(config);
        };
        let mut config: Self =
            check::from_toml_over(&rally_program::config::read(path)?, &Self::default())
                .map_err(|e| Failure::BadInput(anyhow!("{}: {e}", path.display())))?;
        config.files.resolve(path.parent().unwrap_or(Path::new("")));
        Ok(config)
    }

    /// The thesis's task and start: any landing scored (eq. 5.5 as printed) and θ = 0,
    /// the ProMP's mean — what the experiments that compare learners from nothing use.
    pub fn thesis(mut self) -> Self {
        self.task.cost = CostKind::Landing;
        self.policy.start = Start::PrompMean;
        self
    }

    /// The settings of a policy-search algorithm; `model` searches nothing.
    pub fn algorithm(&self, name: AlgorithmName) -> Result<Algorithm, Failure> {
        Ok(match name {
            AlgorithmName::Ppo => self.ppo,
            AlgorithmName::Reps => self.reps,
            AlgorithmName::Npg => self.npg,
            AlgorithmName::Pg => self.pg,
            AlgorithmName::Creps => self.creps,
            AlgorithmName::Crkr => self.crkr,
            AlgorithmName::Model => {
                return Err(Failure::BadInput(anyhow!(
                    "--algo model is the contact-aware prior itself: it searches nothing \
                     (take ppo, reps, npg, pg, creps or crkr)"
                )));
            }
            AlgorithmName::Aim | AlgorithmName::Calibrate | AlgorithmName::Replan => {
                return Err(Failure::BadInput(anyhow!(
                    "--algo aim, calibrate and replan learn from the landings rallyd judges: \
                     they learn with --online only"
                )));
            }
        })
    }

    /// The world as the sim sees it (its config file, or the sim's defaults when the
    /// file is missing), with this config's task.
    pub fn world(&self) -> Result<HittingWorld, Failure> {
        let sim = self.scene()?;
        Ok(HittingWorld {
            ball: sim.ball.properties(),
            gravity: sim.physics.gravity,
            restitution: sim.racket.effective_restitution(),
            friction: sim.racket.effective_friction(),
            mount: sim.arm.mount,
            rest: sim.arm.rest,
            throws: sim.launcher,
            court: sim.court,
            task: self.task.clone(),
        })
    }

    /// The sim's config file (`files.sim`), or the sim's defaults when it is missing.
    pub fn scene(&self) -> Result<SimConfig, Failure> {
        let sim = match std::fs::read_to_string(&self.files.sim) {
            Ok(text) => SimConfig::from_toml(&text).map_err(|e| {
                Failure::BadInput(anyhow!("sim config {}: {e}", self.files.sim.display()))
            })?,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => SimConfig::default(),
            Err(e) => {
                return Err(Failure::BadInput(anyhow!(
                    "cannot read the sim config {}: {e}",
                    self.files.sim.display()
                )));
            }
        };
        Ok(sim)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AlgorithmName {
    Ppo,
    Reps,
    Npg,
    Pg,
    Creps,
    Crkr,
    /// No learning: the contact-aware prior's strokes, fitted on the policy's features.
    Model,
    /// Online only: the error-vector correction of the aim — the landings rallyd judged
    /// against the aim, a Newton step through their fitted Jacobian, baked into the
    /// policy (rally_core::hitting::Aim).
    Aim,
    /// Online only: the model's unknowns calibrated from the landings rallyd judged
    /// (rally_core::hitting::calibrate), the prior re-planned in the calibrated model and
    /// fitted anew, then the aim corrected on it as `aim` does.
    Calibrate,
    /// Online only: `calibrate` without the aim's correction — the calibration and the
    /// re-planned prior alone.
    Replan,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_config_is_the_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/learn.toml");
        let text = std::fs::read_to_string(path).unwrap();
        let config: LearnConfig = check::from_toml_over(&text, &LearnConfig::default()).unwrap();
        assert_eq!(config, LearnConfig::default());
    }

    #[test]
    fn a_bad_algorithm_setting_is_named() {
        let text = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/learn.toml"),
        )
        .unwrap()
        .replace("temperature = 5.0", "temperature = -5.0");
        let error = check::from_toml_over(&text, &LearnConfig::default())
            .unwrap_err()
            .to_string();
        assert!(error.contains("crkr.temperature = -5"), "{error}");
    }

    #[test]
    fn a_bad_horizon_is_named() {
        let mut config = LearnConfig::default();
        config.task.horizon = [0.5, 0.4];
        assert!(
            config
                .validate()
                .unwrap_err()
                .to_string()
                .contains("task.horizon")
        );
    }
}
