//! A hitting policy as one fixed-size message, so the learner can push it to rallyd
//! through shared memory (`rally/daemon/policy`, request-response), and back. Its room
//! is what the hitting task needs (`rally_core::hitting`); a policy that does not fit is
//! refused, never cut to size.

use iceoryx2::prelude::ZeroCopySend;
use nalgebra::{DMatrix, DVector};
use rally_core::hitting::{ACTION_DIM, CONTEXT_DIM, MAX_FEATURES};
use rally_core::policy::{Features, GaussianPolicy, PolicyError, RandomFourierFeatures};
use serde::{Deserialize, Serialize};
use serde_big_array::BigArray;

use super::reason::{self, REASON_BYTES};

/// N(Mᵀφ(s), diag(σ²)) with φ the bias alone (`features` = 1, `context_dim` = 0) or
/// random Fourier features of the state.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("rally::v2::PolicyMessage")]
#[repr(C)]
pub struct PolicyMessage {
    /// How many features φ has (at most `MAX_FEATURES`).
    pub features: u32,
    /// The state's dimension (`CONTEXT_DIM`, or 0 for the bias alone).
    pub context_dim: u32,
    /// θ's dimension (`ACTION_DIM`).
    pub action_dim: u32,
    /// 1 for random Fourier features, 0 for the bias alone.
    pub fourier: u32,
    /// The random Fourier features' bandwidth.
    pub bandwidth: f64,
    /// W, row-major: feature f, state dimension c at f·CONTEXT_DIM + c.
    #[serde(with = "BigArray")]
    pub projection: [f64; MAX_FEATURES * CONTEXT_DIM],
    /// The features' phases b: φ_f(s) = cos(W_f s / bandwidth + b_f).
    #[serde(with = "BigArray")]
    pub phases: [f64; MAX_FEATURES],
    /// M: feature f, action a at f·ACTION_DIM + a.
    #[serde(with = "BigArray")]
    pub weights: [f64; MAX_FEATURES * ACTION_DIM],
    /// The exploration σ per component of θ.
    pub sigma: [f64; ACTION_DIM],
}

/// rallyd's answer to a push.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("rally::v1::PolicyAnswer")]
#[repr(C)]
pub struct PolicyAnswer {
    /// 1 when rallyd took the policy, 0 when it refused it (see `reason`).
    pub accepted: u32,
    /// The version the policy has (accepted), or the version still running (rejected).
    pub version: u64,
    /// Why it was rejected, UTF-8, zero-padded.
    #[serde(with = "BigArray")]
    pub reason: [u8; REASON_BYTES],
}

impl PolicyAnswer {
    /// rallyd took the policy.
    pub fn is_accepted(&self) -> bool {
        self.accepted == 1
    }

    /// Taken as `version`.
    pub fn accepted(version: u64) -> Self {
        Self {
            accepted: 1,
            version,
            reason: [0; REASON_BYTES],
        }
    }

    /// Rejected for `reason` (cut at 255 bytes, on a character boundary).
    pub fn rejected(version: u64, reason: &str) -> Self {
        Self {
            accepted: 0,
            version,
            reason: reason::encode(reason),
        }
    }

    /// Why it was refused (empty when taken).
    pub fn reason(&self) -> &str {
        reason::decode(&self.reason)
    }
}

/// Why a policy does not fit the message.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PolicyMessageError {
    /// A dimension larger than the message carries.
    #[error("the policy has {got} {what}; a policy message carries {allowed}")]
    Size {
        /// Which dimension.
        what: &'static str,
        /// Its size.
        got: usize,
        /// What the message allows.
        allowed: &'static str,
    },
    /// The policy itself is not valid.
    #[error(transparent)]
    Policy(#[from] PolicyError),
}

/// `got` against what a message carries: 1..=max, or 0..=max where 0 is allowed.
fn check_size(
    what: &'static str,
    got: usize,
    max: usize,
    zero: bool,
    allowed: &'static str,
) -> Result<(), PolicyMessageError> {
    if got > max || (got == 0 && !zero) {
        return Err(PolicyMessageError::Size { what, got, allowed });
    }
    Ok(())
}

const FEATURES_ALLOWED: &str = "1 to 1024 features";
const STATE_ALLOWED: &str = "a state of 0 to 12 dimensions";
const ACTIONS_ALLOWED: &str = "1 to 14 actions";

const _: () = assert!(MAX_FEATURES == 1024 && CONTEXT_DIM == 12 && ACTION_DIM == 14);

/// A policy's sizes against what the message carries: pushed or received, the same check.
fn check_sizes(features: usize, context: usize, actions: usize) -> Result<(), PolicyMessageError> {
    check_size("features", features, MAX_FEATURES, false, FEATURES_ALLOWED)?;
    check_size("actions", actions, ACTION_DIM, false, ACTIONS_ALLOWED)?;
    check_size(
        "state dimensions",
        context,
        CONTEXT_DIM,
        true,
        STATE_ALLOWED,
    )
}

impl PolicyMessage {
    /// The message of `policy` (boxed: it is 190 kB), refused when it does not fit.
    pub fn from_policy(policy: &GaussianPolicy) -> Result<Box<Self>, PolicyMessageError> {
        let (features, actions) = (policy.feature_count(), policy.action_dim());
        let context = policy.features().context_dim();
        check_sizes(features, context, actions)?;
        let mut message = Box::new(Self {
            features: features as u32,
            context_dim: context as u32,
            action_dim: actions as u32,
            fourier: 0,
            bandwidth: 1.0,
            projection: [0.0; MAX_FEATURES * CONTEXT_DIM],
            phases: [0.0; MAX_FEATURES],
            weights: [0.0; MAX_FEATURES * ACTION_DIM],
            sigma: [0.0; ACTION_DIM],
        });
        if let Features::RandomFourier(rff) = policy.features() {
            message.fourier = 1;
            message.bandwidth = rff.bandwidth();
            for f in 0..features {
                message.phases[f] = rff.phases()[f];
                for c in 0..context {
                    message.projection[f * CONTEXT_DIM + c] = rff.projection()[(f, c)];
                }
            }
        }
        for f in 0..features {
            for a in 0..actions {
                message.weights[f * ACTION_DIM + a] = policy.weights()[(f, a)];
            }
        }
        for (a, s) in policy.sigma().iter().enumerate() {
            message.sigma[a] = *s;
        }
        Ok(message)
    }

    /// The policy it carries, checked: sizes within bounds, finite values, σ > 0.
    pub fn to_policy(&self) -> Result<GaussianPolicy, PolicyMessageError> {
        let (features, context, actions) = (
            self.features as usize,
            self.context_dim as usize,
            self.action_dim as usize,
        );
        check_sizes(features, context, actions)?;
        let map = match self.fourier {
            1 => {
                let projection = DMatrix::from_fn(features, context, |f, c| {
                    self.projection[f * CONTEXT_DIM + c]
                });
                let phases = DVector::from_fn(features, |f, _| self.phases[f]);
                Features::RandomFourier(
                    RandomFourierFeatures::from_parts(projection, phases, self.bandwidth)
                        .ok_or(PolicyError::BadFeatures)?,
                )
            }
            0 if features == 1 => Features::Bias,
            _ => return Err(PolicyError::BadFeatures.into()),
        };
        let weights = DMatrix::from_fn(features, actions, |f, a| self.weights[f * ACTION_DIM + a]);
        let sigma = DVector::from_fn(actions, |a, _| self.sigma[a]);
        Ok(GaussianPolicy::from_parts(map, weights, &sigma)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand::rngs::SmallRng;

    #[test]
    fn a_policy_survives_the_message_and_bad_ones_are_named() {
        let mut rng = SmallRng::seed_from_u64(1);
        let rff = RandomFourierFeatures::new(50, CONTEXT_DIM, 0.8, &mut rng);
        let policy = GaussianPolicy::contextual(
            Features::RandomFourier(rff),
            &DVector::from_element(ACTION_DIM, 0.3),
            &DVector::from_element(ACTION_DIM, 0.2),
        );
        let message = PolicyMessage::from_policy(&policy).unwrap();
        let back = message.to_policy().unwrap();
        assert_eq!(back.weights(), policy.weights());
        assert!((back.sigma() - policy.sigma()).amax() < 1e-15);
        let mut bad = message.clone();
        bad.sigma[3] = -0.1;
        assert!(
            bad.to_policy()
                .unwrap_err()
                .to_string()
                .contains("σ of action 3")
        );
        let mut bad = message.clone();
        bad.weights[5] = f64::NAN;
        assert!(
            bad.to_policy()
                .unwrap_err()
                .to_string()
                .contains("not finite")
        );
        let mut bad = message;
        bad.features = 5000;
        let error = bad.to_policy().unwrap_err().to_string();
        assert!(
            error.contains("5000 features") && error.contains("1 to 1024"),
            "{error}"
        );
        let answer = PolicyAnswer::rejected(2, "the policy expects 3 actions");
        assert_eq!(answer.reason(), "the policy expects 3 actions");
    }
}
