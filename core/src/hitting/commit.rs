//! The commit: from the predicted crossing and the horizon T to the weights of the
//! conditioned, time-scaled ProMP — state, policy sample, ρ, conditioning — in one tick
//! and without allocating.

use rand::Rng;

use super::meta::{MetaParameterBounds, meta_parameters};
use super::{CONTEXT_DIM, context};
use crate::ball::Crossing;
use crate::movement::{ProMp, ProMpError, ViaPointConditioner};
use crate::policy::GaussianPolicy;

/// Why a policy cannot be committed with.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CommitError {
    /// More features than rallyd has room for: the policy's count.
    #[error("the policy has {0} features; rallyd takes at most {max}", max = super::MAX_FEATURES)]
    TooManyFeatures(usize),
    #[error(
        "the policy expects a {0}-dimensional state; the hit's has {CONTEXT_DIM} (s = [x_b; ẋ_b; T; τ_des; ω_b]; 0 for an episodic policy)"
    )]
    /// The policy's state is not the hit's: its dimension.
    StateDimensions(usize),
    #[error(
        "the policy has {actions} actions; the hit's θ has {rho} (q and q̇ at the hit per joint)"
    )]
    /// The policy's actions are not the hit's θ.
    ActionDimensions {
        /// The policy's actions.
        actions: usize,
        /// ρ's dimension, 2 per joint.
        rho: usize,
    },
    /// The ProMP cannot be conditioned.
    #[error(transparent)]
    ProMp(#[from] ProMpError),
    /// The policy is not valid.
    #[error(transparent)]
    Policy(#[from] crate::policy::PolicyError),
}

/// The commit of a hitting movement: a ball's state s in, the policy's θ, its ρ = [q; q̇]
/// at the hit within the ProMP's bounds and the conditioned ProMP's weights out, with no
/// allocation (its buffers are made once, for the largest policy).
pub struct Committer {
    /// The policy θ is drawn from.
    pub policy: GaussianPolicy,
    conditioner: ViaPointConditioner,
    bounds: MetaParameterBounds,
    phi: Vec<f64>,
    /// The last commit's state s.
    pub context: [f64; CONTEXT_DIM],
    /// The last commit's θ (sigmoid space).
    pub theta: Vec<f64>,
    /// The last commit's exploration, θ less the policy's mean at its state (zeros when
    /// it took the mean): a re-aim keeps it.
    exploration: Vec<f64>,
    /// The last commit's ρ = [q; q̇] at the hit.
    pub rho: Vec<f64>,
    /// The last commit's conditioned ProMP weights.
    pub weights: Vec<f64>,
}

impl Committer {
    /// For `promp` hit at phase `hit_phase`, with `policy` over s = [x_b; ẋ_b; T; τ_des; ω_b] and
    /// θ of 2·dof values.
    pub fn new(promp: &ProMp, hit_phase: f64, policy: GaussianPolicy) -> Result<Self, CommitError> {
        let dof = promp.dof();
        Self::check(&policy, dof)?;
        // Room for the largest policy a push can bring, so a swap never allocates.
        let mut phi = Vec::with_capacity(policy.feature_count().max(super::MAX_FEATURES));
        phi.resize(policy.feature_count(), 0.0);
        Ok(Self {
            phi,
            theta: vec![0.0; 2 * dof],
            exploration: vec![0.0; 2 * dof],
            rho: vec![0.0; 2 * dof],
            weights: vec![0.0; promp.mean.len()],
            conditioner: ViaPointConditioner::new(promp, hit_phase),
            bounds: MetaParameterBounds::new(dof),
            context: [0.0; CONTEXT_DIM],
            policy,
        })
    }

    /// Refuses a policy whose state or action sizes do not fit the task, whose values are
    /// not finite, or whose θ could be NaN for a state the task can have.
    pub fn check(policy: &GaussianPolicy, dof: usize) -> Result<(), CommitError> {
        let state = policy.features().context_dim();
        if state != CONTEXT_DIM && state != 0 {
            return Err(CommitError::StateDimensions(state));
        }
        if policy.action_dim() != 2 * dof {
            return Err(CommitError::ActionDimensions {
                actions: policy.action_dim(),
                rho: 2 * dof,
            });
        }
        if policy.feature_count() > super::MAX_FEATURES {
            return Err(CommitError::TooManyFeatures(policy.feature_count()));
        }
        policy.validate()?;
        policy.check_bounded(&super::STATE_BOUND)?;
        Ok(())
    }

    /// Swaps the policy (between episodes), refusing one that does not fit, and hands
    /// back the old one (to be dropped off the control path). Within the capacity set up
    /// front (any policy a push can bring) this allocates nothing.
    pub fn set_policy(&mut self, policy: GaussianPolicy) -> Result<GaussianPolicy, CommitError> {
        Self::check(&policy, self.conditioner.dof())?;
        self.phi.resize(policy.feature_count(), 0.0);
        Ok(std::mem::replace(&mut self.policy, policy))
    }

    /// Commits to hitting the ball predicted at `crossing`, `horizon` s from now, back to
    /// `target` (τ_des, x and y on the floor): θ drawn from the policy (its mean when
    /// `explore` is false), ρ(θ), and the ProMP conditioned on ρ over a movement of
    /// `duration` s, whose weights are then in `self.weights`.
    pub fn commit(
        &mut self,
        crossing: &Crossing,
        horizon: f64,
        target: [f64; 2],
        duration: f64,
        explore: bool,
        rng: &mut impl Rng,
    ) -> Result<&[f64], CommitError> {
        if explore {
            self.policy.exploration(rng, &mut self.exploration);
        } else {
            self.exploration.fill(0.0);
        }
        self.reaim(crossing, horizon, target, duration)
    }

    /// Aims the committed stroke anew at `crossing` (the prediction moved while the
    /// stroke was under way), its hit `horizon` s after the stroke's start: θ is the
    /// policy's mean at the new state plus the commit's own exploration, so that a
    /// learning episode stays one draw of the policy, at the state it was played for.
    pub fn reaim(
        &mut self,
        crossing: &Crossing,
        horizon: f64,
        target: [f64; 2],
        duration: f64,
    ) -> Result<&[f64], CommitError> {
        self.context = context(crossing, horizon, target);
        self.policy
            .features()
            .evaluate(&self.context, &mut self.phi);
        self.policy.mean(&self.phi, &mut self.theta);
        for (theta, exploration) in self.theta.iter_mut().zip(&self.exploration) {
            *theta += exploration;
        }
        self.bounds.update(&self.conditioner, duration);
        meta_parameters(&self.theta, &self.bounds, &mut self.rho);
        let dof = self.conditioner.dof();
        let (q, qd) = self.rho.split_at(dof);
        self.conditioner
            .condition_mean(q, qd, duration, 0.0, &mut self.weights)?;
        Ok(&self.weights)
    }

    /// ρ's bounds, ρ_min and ρ_max.
    pub fn bounds(&self) -> &MetaParameterBounds {
        &self.bounds
    }
}
