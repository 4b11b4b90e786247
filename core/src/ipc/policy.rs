//! A hitting policy as one fixed-size message, so the learner can push it to rallyd
//! through shared memory (`rally/daemon/policy`, request-response), and back.

use iceoryx2::prelude::ZeroCopySend;
use nalgebra::{DMatrix, DVector};

use crate::policy::{Features, GaussianPolicy, PolicyError, RandomFourierFeatures};

/// The largest policy a message carries: features (the bias among them), state and
/// action dimensions.
pub const MAX_FEATURES: usize = 1024;
pub const MAX_CONTEXT: usize = 12;
pub const MAX_ACTIONS: usize = 14;

/// N(Mᵀφ(s), diag(σ²)) with φ the bias alone (`features` = 1, `context_dim` = 0) or
/// random Fourier features.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct PolicyMessage {
    pub features: u32,
    pub context_dim: u32,
    pub action_dim: u32,
    /// 1 for random Fourier features, 0 for the bias alone.
    pub fourier: u32,
    pub bandwidth: f64,
    /// W, row-major: feature f, context dimension c at f·MAX_CONTEXT + c.
    pub projection: [f64; MAX_FEATURES * MAX_CONTEXT],
    pub phases: [f64; MAX_FEATURES],
    /// M: feature f, action a at f·MAX_ACTIONS + a.
    pub weights: [f64; MAX_FEATURES * MAX_ACTIONS],
    pub sigma: [f64; MAX_ACTIONS],
}

/// rallyd's answer to a push.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct PolicyAnswer {
    pub accepted: u32,
    /// The version the policy has (accepted), or the version still running (rejected).
    pub version: u64,
    /// Why it was rejected, UTF-8, zero-padded.
    pub reason: [u8; 256],
}

impl PolicyAnswer {
    pub fn accepted(version: u64) -> Self {
        Self {
            accepted: 1,
            version,
            reason: [0; 256],
        }
    }

    pub fn rejected(version: u64, reason: &str) -> Self {
        let mut bytes = [0u8; 256];
        let mut end = reason.len().min(255);
        while !reason.is_char_boundary(end) {
            end -= 1;
        }
        bytes[..end].copy_from_slice(&reason.as_bytes()[..end]);
        Self {
            accepted: 0,
            version,
            reason: bytes,
        }
    }

    pub fn reason(&self) -> &str {
        let end = self
            .reason
            .iter()
            .position(|b| *b == 0)
            .unwrap_or(self.reason.len());
        std::str::from_utf8(&self.reason[..end]).unwrap_or("(not UTF-8)")
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PolicyMessageError {
    #[error("the policy has {got} {what}; a message carries at most {max}")]
    TooLarge {
        what: &'static str,
        got: usize,
        max: usize,
    },
    #[error(transparent)]
    Policy(#[from] PolicyError),
}

impl PolicyMessage {
    /// The message of `policy` (boxed: it is 188 kB).
    pub fn from_policy(policy: &GaussianPolicy) -> Result<Box<Self>, PolicyMessageError> {
        let (features, actions) = (policy.feature_count(), policy.action_dim());
        let context = policy.features().context_dim();
        for (what, got, max) in [
            ("features", features, MAX_FEATURES),
            ("actions", actions, MAX_ACTIONS),
            ("state dimensions", context, MAX_CONTEXT),
        ] {
            if got > max {
                return Err(PolicyMessageError::TooLarge { what, got, max });
            }
        }
        let mut message = Box::new(Self {
            features: features as u32,
            context_dim: context as u32,
            action_dim: actions as u32,
            fourier: 0,
            bandwidth: 1.0,
            projection: [0.0; MAX_FEATURES * MAX_CONTEXT],
            phases: [0.0; MAX_FEATURES],
            weights: [0.0; MAX_FEATURES * MAX_ACTIONS],
            sigma: [0.0; MAX_ACTIONS],
        });
        if let Features::RandomFourier(rff) = policy.features() {
            message.fourier = 1;
            message.bandwidth = rff.bandwidth();
            for f in 0..features {
                message.phases[f] = rff.phases()[f];
                for c in 0..context {
                    message.projection[f * MAX_CONTEXT + c] = rff.projection()[(f, c)];
                }
            }
        }
        for f in 0..features {
            for a in 0..actions {
                message.weights[f * MAX_ACTIONS + a] = policy.weights()[(f, a)];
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
        for (what, got, max) in [
            ("features", features, MAX_FEATURES),
            ("actions", actions, MAX_ACTIONS),
            ("state dimensions", context, MAX_CONTEXT),
        ] {
            if got > max || (got == 0 && what != "state dimensions") {
                return Err(PolicyMessageError::TooLarge { what, got, max });
            }
        }
        let map = if self.fourier == 1 {
            let projection = DMatrix::from_fn(features, context, |f, c| {
                self.projection[f * MAX_CONTEXT + c]
            });
            let phases = DVector::from_fn(features, |f, _| self.phases[f]);
            Features::RandomFourier(
                RandomFourierFeatures::from_parts(projection, phases, self.bandwidth)
                    .ok_or(PolicyError::BadFeatures)?,
            )
        } else {
            if features != 1 {
                return Err(PolicyError::BadFeatures.into());
            }
            Features::Bias
        };
        let weights = DMatrix::from_fn(features, actions, |f, a| self.weights[f * MAX_ACTIONS + a]);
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
        let rff = RandomFourierFeatures::new(50, 7, 0.8, &mut rng);
        let policy = GaussianPolicy::contextual(
            Features::RandomFourier(rff),
            &DVector::from_element(14, 0.3),
            &DVector::from_element(14, 0.2),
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
        assert!(
            bad.to_policy()
                .unwrap_err()
                .to_string()
                .contains("features")
        );
        let answer = PolicyAnswer::rejected(2, "the policy expects 3 actions");
        assert_eq!(answer.reason(), "the policy expects 3 actions");
    }
}
