//! The hitting task as the learner sees it (thesis ch. 5.3): contexts from the launcher's
//! own throw distribution, θ → ρ within ±3σ of the ProMP at the hit, and a fast
//! kinematic evaluation of the stroke — the racket head's pose and twist at the hit from
//! forward kinematics and the Jacobian, the contact with the strung ellipse, the ball's
//! drag flight to the floor — scored by eq. 5.5.
//!
//! The ProMP conditioned on ρ passes exactly through it (tests in movement/), so the
//! head at the hit follows from ρ alone and the conditioning itself is rallyd's job; the
//! ProMP enters here through the bounds of ρ, which depend on the stroke's duration.

use nalgebra::{Isometry3, Translation3, Vector3};
use rand::RngExt;
use rand::rngs::SmallRng;
use serde::{Deserialize, Serialize};

use super::contact::{Strike, strike};
use super::meta::{MetaParameterBounds, meta_parameters};
use super::{CONTEXT_DIM, HitOutcome, cost};
use crate::ball::crossing::predict_crossing;
use crate::ball::throw::Interval;
use crate::ball::{BallProperties, CrossingPlane, FlightModel, Integration, ThrowDistribution};
use crate::movement::{ProMp, ViaPointConditioner};
use crate::policy_search::Task;
use crate::robot::{Arm, Frame, ModelError, Racket};

/// How long around the planned instant the racket's pose is taken to hold, s: a ball
/// further from the strings' plane than this many seconds of closing speed is a miss.
const CONTACT_WINDOW: f64 = 0.02;

/// What the learner is told about the world; the sim's config supplies the first five so
/// that the learner trains on the launcher's throws and the sim's racket.
#[derive(Clone, Debug, PartialEq)]
pub struct HittingWorld {
    pub throws: ThrowDistribution,
    pub ball: BallProperties,
    pub gravity: f64,
    /// Ball on strings.
    pub restitution: f64,
    /// The arm's shoulder (URDF root) in the world; the arm is mounted upright.
    pub mount: [f64; 3],
    pub task: TaskConfig,
}

/// The learning task's own settings (config/learn.toml's `[task]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TaskConfig {
    /// T, the time from the commit to the crossing, drawn per episode from this range, s.
    pub horizon: Interval,
    /// τ_des: where a returned ball should land (eq. 5.5), world, m.
    pub target: [f64; 3],
    /// ρ spans this many σ of the ProMP at the hit (3 in the thesis).
    pub width: f64,
}

impl Default for TaskConfig {
    fn default() -> Self {
        Self {
            horizon: [0.40, 0.50],
            target: [5.0, 0.0, 0.0],
            width: 3.0,
        }
    }
}

/// One evaluated stroke.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stroke {
    pub outcome: HitOutcome,
    pub strike: Option<Strike>,
    pub cost: f64,
}

impl Stroke {
    pub fn hit(&self) -> bool {
        self.strike.is_some()
    }
}

pub struct HittingTask {
    world: HittingWorld,
    flight: FlightModel,
    arm: Arm,
    head: Frame,
    racket: Racket,
    mount: Isometry3<f64>,
    conditioner: ViaPointConditioner,
    hit_phase: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum TaskError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("the ProMP has {promp} joints, the arm {arm}")]
    Joints { promp: usize, arm: usize },
    #[error("the ProMP has no hit phase (fit it with `rally promp fit`)")]
    NoHitPhase,
    #[error("the horizon range [{0}, {1}] s must be positive and ordered")]
    Horizon(f64, f64),
}

impl HittingTask {
    /// The task for the arm and racket of `urdf` (head link `racket_head`) playing
    /// `promp`.
    pub fn new(world: HittingWorld, urdf: &str, promp: &ProMp) -> Result<Self, TaskError> {
        let arm = Arm::from_urdf(urdf, "racket_head")?;
        let head = arm
            .frame("racket_head")
            .cloned()
            .ok_or_else(|| ModelError::NoSuchLink("racket_head".into()))?;
        let racket = Racket::from_urdf(urdf, "racket_head")?;
        if promp.dof() != arm.dof() {
            return Err(TaskError::Joints {
                promp: promp.dof(),
                arm: arm.dof(),
            });
        }
        let hit_phase = promp.hit_phase.ok_or(TaskError::NoHitPhase)?;
        let [lo, hi] = world.task.horizon;
        if !(lo > 0.0 && hi >= lo) {
            return Err(TaskError::Horizon(lo, hi));
        }
        let [mx, my, mz] = world.mount;
        Ok(Self {
            flight: FlightModel::new(world.gravity),
            mount: Isometry3::from_parts(Translation3::new(mx, my, mz), Default::default()),
            conditioner: ViaPointConditioner::new(promp, hit_phase),
            hit_phase,
            world,
            arm,
            head,
            racket,
        })
    }

    pub fn world(&self) -> &HittingWorld {
        &self.world
    }

    /// θ's dimension: joint positions and velocities at the hit.
    pub fn action_dim(&self) -> usize {
        2 * self.arm.dof()
    }

    /// The stroke θ plays on the ball of `context` (s = [x_b; ẋ_b; T]), scored.
    pub fn evaluate(&self, context: &[f64], theta: &[f64]) -> Stroke {
        let dof = self.arm.dof();
        let horizon = context[6];
        let mut bounds = MetaParameterBounds::new(dof);
        bounds.update(
            &self.conditioner,
            horizon / self.hit_phase,
            self.world.task.width,
        );
        let mut rho = vec![0.0; 2 * dof];
        meta_parameters(theta, &bounds, &mut rho);
        let (q, qd) = rho.split_at(dof);
        let pose = self.mount * self.arm.pose(q, &self.head);
        let twist = self.arm.twist(q, qd, &self.head);
        let ball = Vector3::new(context[0], context[1], context[2]);
        let ball_velocity = Vector3::new(context[3], context[4], context[5]);
        let strike = strike(
            &self.racket,
            &pose,
            &twist,
            &ball,
            &ball_velocity,
            self.world.restitution,
            CONTACT_WINDOW,
        );
        let outcome = HitOutcome {
            ball_at_hit: ball,
            racket_at_hit: pose.translation.vector,
            landing: strike.and_then(|s| self.landing(&s)),
        };
        Stroke {
            cost: cost(&outcome, &Vector3::from(self.world.task.target)),
            outcome,
            strike,
        }
    }

    /// Where a struck ball first reaches the floor (its centre one radius above it).
    fn landing(&self, strike: &Strike) -> Option<Vector3<f64>> {
        let state =
            crate::ball::BallState::new(strike.point, strike.velocity, self.world.ball.drag);
        let integration = Integration {
            step: 0.01,
            horizon: 10.0,
        };
        let plane = CrossingPlane::floor(self.world.ball.radius);
        predict_crossing(&self.flight, 0.0, &state.to_vector(), plane, integration)
            .map(|c| c.position)
    }
}

impl Task for HittingTask {
    fn context_dim(&self) -> usize {
        CONTEXT_DIM
    }

    /// A throw of the launcher's distribution, its true crossing of the hitting plane,
    /// and T from the configured range.
    fn sample_context(&self, rng: &mut SmallRng, out: &mut [f64]) {
        let throw = self
            .world
            .throws
            .sample(&self.flight, self.world.ball.drag, rng);
        let at_plane = self
            .flight
            .propagate(&throw.launch.to_vector(), throw.flight_time, 0.01);
        out[..6].copy_from_slice(&at_plane.as_slice()[..6]);
        let [lo, hi] = self.world.task.horizon;
        out[6] = if hi > lo {
            rng.random_range(lo..=hi)
        } else {
            lo
        };
    }

    fn rollout(&self, context: &[f64], theta: &[f64], _rng: &mut SmallRng) -> f64 {
        -self.evaluate(context, theta).cost
    }
}
