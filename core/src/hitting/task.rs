//! The hitting task as the learner sees it (thesis ch. 5.3): contexts from the launcher's
//! own throw distribution, θ → ρ within ±`WIDTH` σ of the ProMP at the hit, and a fast
//! kinematic evaluation of the stroke — the racket head's pose and twist at the hit from
//! forward kinematics and the Jacobian, the contact with the strung ellipse, the ball's
//! drag flight to the floor — scored by eq. 5.5.
//!
//! The ProMP conditioned on ρ passes exactly through it (tests in movement/), so the
//! head at the hit follows from ρ alone. The conditioned, time-scaled stroke is still
//! played here, to check it against the joints' velocity limits: rallyd's safety layer
//! clamps a faster setpoint, the arm then lags its plan and misses, so a stroke that is
//! too fast is a miss here too, with a penalty that grows with the excess so that the
//! learner is led back to strokes the arm can play (an addition to eq. 5.5).

use std::sync::Mutex;

use nalgebra::{Isometry3, Translation3, Vector3};
use rand::RngExt;
use rand::rngs::SmallRng;
use serde::{Deserialize, Serialize};

use super::contact::{Incoming, Strike, StringContact, strike};
use super::meta::{MetaParameterBounds, meta_parameters, meta_parameters_inverse};
use super::prior::{ContactPrior, NoPlan, ReturnPlan};
use super::{
    CONTEXT_DIM, HitOutcome, SPIN_INDICES, TARGET_INDICES, cost, incoming_of, return_cost,
};
use crate::ball::throw::Interval;
use crate::ball::{BallProperties, BallState, FlightModel, ThrowDistribution};
use crate::court::{Court, Judged};
use crate::movement::{ProMp, StartBlend, Trajectory, ViaPointConditioner};
use crate::policy_search::Task;
use crate::robot::{Arm, DynamicsScratch, Frame, ModelError, Racket};

/// How long around the planned instant the racket's pose is taken to hold, s: a ball
/// further from the strings' plane than this many seconds of closing speed is a miss.
const CONTACT_WINDOW: f64 = 0.02;

/// Points along a stroke's approach to the hit at which it is checked against the limits.
const FEASIBILITY_SAMPLES: usize = 48;

/// How far inside the joint ranges a stroke must stay, rad: rallyd's safety layer clamps
/// setpoints this far inside them (`control.limit_margin`).
const RANGE_MARGIN: f64 = 0.02;

/// Cost per unit of [`Demand::total`].
const EXCESS_COST: f64 = 10.0;

/// What the learner is told about the world; the sim's config supplies the first five so
/// that the learner trains on the launcher's throws and the sim's racket.
#[derive(Clone, Debug, PartialEq)]
pub struct HittingWorld {
    /// The launcher's throws.
    pub throws: ThrowDistribution,
    /// The ball's properties.
    pub ball: BallProperties,
    /// Gravity, m/s².
    pub gravity: f64,
    /// Ball on strings: the effective restitution of the sim's contact
    /// (`RacketConfig::effective_restitution`).
    pub restitution: f64,
    /// Ball on strings: the effective Coulomb friction of the sim's contact
    /// (`RacketConfig::effective_friction`).
    pub friction: f64,
    /// The arm's shoulder (URDF root) in the world; the arm is mounted upright.
    pub mount: [f64; 3],
    /// Where the arm waits for a ball and starts each stroke from, rad.
    pub rest: Vec<f64>,
    /// The net a return must clear and the half it must land in.
    pub court: Court,
    /// The task's settings (cost, horizon, target spread).
    pub task: TaskConfig,
}

impl HittingWorld {
    /// The ball on the strings.
    pub fn strings(&self) -> StringContact {
        StringContact::new(self.restitution, self.friction, &self.ball)
    }
}

/// The learning task's own settings (config/learn.toml's `[task]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TaskConfig {
    /// T, the time from the commit to the crossing, drawn per episode from this range, s.
    pub horizon: Interval,
    /// τ_des: where a returned ball should land (eq. 5.5), world, m; the centre of
    /// the targets when they are spread.
    pub target: [f64; 3],
    /// τ_des drawn per episode from `target` ± this in x and y, m (0: one target).
    pub target_spread: [f64; 2],
    /// What an episode's landing term scores.
    pub cost: CostKind,
    /// The contact-aware prior's returns clear the net by at least this, m.
    pub clearance: f64,
}

/// The landing term c_t of eq. 5.5.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CostKind {
    /// A return (over the net and in) costs its L1 distance to τ_des; a hit that is not
    /// returned costs as a miss does.
    Return,
    /// The thesis's: any hit costs its landing's L1 distance to τ_des, net or no net.
    Landing,
}

impl Default for TaskConfig {
    fn default() -> Self {
        Self {
            horizon: [0.60, 0.70],
            target: [5.35, 0.0, 0.0],
            target_spread: [2.0, 1.75],
            cost: CostKind::Return,
            clearance: super::CLEARANCE,
        }
    }
}

impl crate::check::Validate for TaskConfig {
    fn validate(&self) -> crate::check::Checked {
        use crate::check::{all_within, ordered};
        let max = super::MAX_TARGET;
        ordered("horizon", self.horizon, 0.05..=2.0, "s")?;
        all_within("target", &self.target, -max..=max, "m")?;
        all_within("target_spread", &self.target_spread, 0.0..=max, "m")?;
        crate::check::within("clearance", self.clearance, 0.0..=5.0, "m")
    }
}

/// What a stroke asks of the arm beyond its limits on the way to the hit (the
/// follow-through may lag harmlessly); all zero is a stroke the arm plays as planned.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Demand {
    /// Σⱼ max(0, peak |q̇ⱼ| / q̇ⱼ,max − 1): rallyd's safety layer would clamp the setpoints.
    pub speed: f64,
    /// Σⱼ max(0, peak |τⱼ| / τⱼ,max − 1), τ from the arm's inverse dynamics without
    /// gravity (compensated, as in the sim): the motor saturates and the arm lags.
    pub torque: f64,
    /// The furthest the stroke leaves a joint's range, rad: clamped by the safety layer.
    pub range: f64,
}

impl Demand {
    pub fn total(&self) -> f64 {
        self.speed + self.torque + self.range
    }
}

/// One evaluated stroke.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stroke {
    /// Whether and how the racket met the ball.
    pub outcome: HitOutcome,
    /// The contact, if the ball was hit.
    pub strike: Option<Strike>,
    /// How the struck ball's flight ended (None: not hit).
    pub judged: Option<Judged>,
    /// What the conditioned stroke asks of the arm beyond its limits.
    pub demand: Demand,
    /// The stroke's cost, the task's reward negated.
    pub cost: f64,
}

impl Stroke {
    /// Whether the racket struck the ball.
    pub fn hit(&self) -> bool {
        self.strike.is_some()
    }

    /// Over the net and in.
    pub fn returned(&self) -> bool {
        self.judged.is_some_and(|j| j.returned())
    }
}

/// The robot-badminton hitting task: a ball's state s, a θ in, the ProMP conditioned on θ's
/// ρ and played on the arm against the ball's flight, the stroke judged and costed; fast
/// and pure, for the learners' rollouts.
pub struct HittingTask {
    world: HittingWorld,
    flight: FlightModel,
    arm: Arm,
    head: Frame,
    racket: Racket,
    mount: Isometry3<f64>,
    /// A stroke's playback, cloned into each thread's scratch.
    trajectory: Trajectory,
    conditioner: ViaPointConditioner,
    velocity_limits: Vec<f64>,
    /// The joint ranges a stroke must stay in, [`RANGE_MARGIN`] inside the URDF's.
    ranges: Vec<(f64, f64)>,
    hit_phase: f64,
    prior: ContactPrior,
    /// Conditioning and playback buffers, one set per thread at work (rollouts run on
    /// rayon); a set is taken for one evaluation and put back.
    scratch: Mutex<Vec<Scratch>>,
}

struct Scratch {
    conditioner: ViaPointConditioner,
    trajectory: Trajectory,
    bounds: MetaParameterBounds,
    rho: Vec<f64>,
    weights: Vec<f64>,
    /// q, q̇, q̈ of one setpoint, the peak |q̇| so far and the start's offset, per joint.
    joints: [Vec<f64>; 5],
    dynamics: DynamicsScratch,
    /// The inertial torques of one setpoint and their peaks so far, per joint.
    torque: Vec<f64>,
    peak_torque: Vec<f64>,
}

/// Why the task could not be built.
#[derive(Debug, thiserror::Error)]
pub enum TaskError {
    /// The robot model is not valid.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The ProMP's joints are not the arm's.
    #[error("the ProMP has {promp} joints, the arm {arm}")]
    Joints {
        /// The ProMP's joints.
        promp: usize,
        /// The arm's joints.
        arm: usize,
    },
    /// The ProMP has no hit phase.
    #[error("the ProMP has no hit phase (fit it with `rally promp fit`)")]
    NoHitPhase,
    /// The rest posture's joints are not the arm's.
    #[error("the rest posture has {got} joints, the arm {arm}")]
    Rest {
        /// The rest posture's.
        got: usize,
        /// The arm's joints.
        arm: usize,
    },
    /// The horizon range [min, max] is not positive and ordered, s.
    #[error("the horizon range [{0}, {1}] s must be positive and ordered")]
    Horizon(f64, f64),
    /// The target spread is not two finite values ≥ 0, m.
    #[error("target_spread = {0:?}: want two finite values ≥ 0, m")]
    TargetSpread([f64; 2]),
}

impl HittingTask {
    /// The task for the arm and racket of `urdf` (head link `racket_head`) playing
    /// `promp`.
    pub fn new(world: HittingWorld, urdf: &str, promp: &ProMp) -> Result<Self, TaskError> {
        let arm = Arm::from_urdf(urdf, crate::robot::RACKET_HEAD)?;
        let head = arm
            .frame(crate::robot::RACKET_HEAD)
            .cloned()
            .ok_or_else(|| ModelError::NoSuchLink(crate::robot::RACKET_HEAD.into()))?;
        let racket = Racket::from_urdf(urdf, crate::robot::RACKET_HEAD)?;
        if promp.dof() != arm.dof() {
            return Err(TaskError::Joints {
                promp: promp.dof(),
                arm: arm.dof(),
            });
        }
        let hit_phase = promp.hit_phase.ok_or(TaskError::NoHitPhase)?;
        if world.rest.len() != arm.dof() {
            return Err(TaskError::Rest {
                got: world.rest.len(),
                arm: arm.dof(),
            });
        }
        let [lo, hi] = world.task.horizon;
        if !(lo > 0.0 && hi >= lo) {
            return Err(TaskError::Horizon(lo, hi));
        }
        let spread = world.task.target_spread;
        if !spread.iter().all(|s| s.is_finite() && *s >= 0.0) {
            return Err(TaskError::TargetSpread(spread));
        }
        let [mx, my, mz] = world.mount;
        let flight = FlightModel::new(world.gravity).with_magnus(world.ball.magnus);
        let prior = ContactPrior {
            flight,
            court: world.court.clone(),
            drag: world.ball.drag,
            strings: world.strings(),
            clearance: world.task.clearance,
            arm: arm.clone(),
            head: head.clone(),
            mount: Vector3::new(mx, my, mz),
        };
        Ok(Self {
            prior,
            flight,
            mount: Isometry3::from_parts(Translation3::new(mx, my, mz), Default::default()),
            conditioner: ViaPointConditioner::new(promp, hit_phase),
            velocity_limits: arm.joints.iter().map(|j| j.velocity).collect(),
            ranges: arm
                .joints
                .iter()
                .map(|j| (j.lower + RANGE_MARGIN, j.upper - RANGE_MARGIN))
                .collect(),
            trajectory: promp.trajectory(&promp.mean, promp.duration),
            scratch: Mutex::new(Vec::new()),
            hit_phase,
            world,
            arm,
            head,
            racket,
        })
    }

    /// This task played in a world unlike the model, as far as a kinematic task can
    /// play one: the strings' restitution and the ball's drag scaled, the racket mounted
    /// off (`departures`' motors, command delay and cameras are not the task's: a caller
    /// that wants them adds them to the ball the strokes meet). The prior inside stays
    /// the model's. Refused when the restitution would pass 1.
    pub fn unlike_the_model(
        &self,
        departures: &crate::scene::WorldConfig,
    ) -> Result<Self, crate::check::Invalid> {
        let mut world = self.world.clone();
        world.restitution = departures.restitution(self.world.restitution)?;
        world.friction *= departures.racket_friction_factor;
        world.ball.drag *= departures.drag_factor;
        let mut head = self.head.clone();
        head.offset = departures.racket_mounting() * self.head.offset;
        Ok(Self {
            world,
            flight: self.flight,
            arm: self.arm.clone(),
            head,
            racket: self.racket.clone(),
            mount: self.mount,
            trajectory: self.trajectory.clone(),
            conditioner: self.conditioner.clone(),
            velocity_limits: self.velocity_limits.clone(),
            ranges: self.ranges.clone(),
            hit_phase: self.hit_phase,
            prior: self.prior.clone(),
            scratch: Mutex::new(Vec::new()),
        })
    }

    /// The model itself changed by `departures` (as [`Self::unlike_the_model`] plays
    /// them), its prior too: the prior then plans its strokes for that world — the model
    /// re-planned once a robot's episodes have calibrated its unknowns.
    pub fn replanned(
        &self,
        departures: &crate::scene::WorldConfig,
    ) -> Result<Self, crate::check::Invalid> {
        let mut task = self.unlike_the_model(departures)?;
        task.prior.strings = task.world.strings();
        task.prior.drag = task.world.ball.drag;
        task.prior.head = task.head.clone();
        Ok(task)
    }

    /// The world the task plays.
    pub fn world(&self) -> &HittingWorld {
        &self.world
    }

    /// The contact-aware prior's stroke for the ball of `context` (its plan), and its θ
    /// into `theta`: ρ mapped back through eq. 5.7, a ρ beyond the ProMP's ±`WIDTH` σ
    /// taken at the edge.
    pub fn model(&self, context: &[f64], theta: &mut [f64]) -> Result<ReturnPlan, NoPlan> {
        let duration = context[6] / self.hit_phase;
        let mut bounds = MetaParameterBounds::new(self.arm.dof());
        bounds.update(&self.conditioner, duration);
        let target = [
            context[TARGET_INDICES.start],
            context[TARGET_INDICES.start + 1],
        ];
        let plan = self
            .prior
            .plan(&incoming_of(context), target, bounds.mean_q())?;
        let rho: Vec<f64> = plan.q.iter().chain(plan.qd.iter()).copied().collect();
        meta_parameters_inverse(&rho, &bounds, theta);
        Ok(plan)
    }

    /// τ_des of `context`, on the floor the configured target lies on.
    pub fn target_of(&self, context: &[f64]) -> Vector3<f64> {
        Vector3::new(
            context[TARGET_INDICES.start],
            context[TARGET_INDICES.start + 1],
            self.world.task.target[2],
        )
    }

    /// θ's dimension: joint positions and velocities at the hit.
    pub fn action_dim(&self) -> usize {
        2 * self.arm.dof()
    }

    /// The stroke θ plays on the ball of `context` (s = [x_b; ẋ_b; T; τ_des; ω_b]),
    /// scored.
    pub fn evaluate(&self, context: &[f64], theta: &[f64]) -> Stroke {
        self.evaluate_against(context, theta, &incoming_of(context))
    }

    /// The stroke θ plays for the predicted ball of `context`, met by the true ball:
    /// `ball` is its position and velocity at the instant the stroke was planned to hit
    /// (the commit plus T). A prediction error is a miss when it leaves the strings.
    pub fn evaluate_against(&self, context: &[f64], theta: &[f64], ball: &Incoming) -> Stroke {
        let mut scratch = self.take_scratch();
        let stroke = self.evaluate_with(&mut scratch, context, theta, ball);
        if let Ok(mut pool) = self.scratch.lock() {
            pool.push(scratch);
        }
        stroke
    }

    fn evaluate_with(
        &self,
        scratch: &mut Scratch,
        context: &[f64],
        theta: &[f64],
        ball: &Incoming,
    ) -> Stroke {
        let dof = self.arm.dof();
        let horizon = context[6];
        let duration = horizon / self.hit_phase;
        scratch.bounds.update(&self.conditioner, duration);
        meta_parameters(theta, &scratch.bounds, &mut scratch.rho);
        let demand = self.demand(scratch, duration);
        let (q, qd) = scratch.rho.split_at(dof);
        let pose = self.mount * self.arm.pose(q, &self.head);
        let twist = self.arm.twist(q, qd, &self.head);
        let strings = self.world.strings();
        let strike = strike(&self.racket, &pose, &twist, ball, &strings, CONTACT_WINDOW)
            .filter(|_| demand.speed == 0.0);
        let judged = strike.map(|s| {
            let state = BallState::new(s.point, s.velocity, self.world.ball.drag);
            let flight = self.flight.with_spin(s.spin);
            self.world
                .court
                .judge(&flight, &state, self.world.ball.radius)
        });
        let outcome = HitOutcome {
            ball_at_hit: ball.position,
            racket_at_hit: pose.translation.vector,
            landing: judged.and_then(|j| j.landing),
            returned: judged.is_some_and(|j| j.returned()),
        };
        let target = self.target_of(context);
        let landing_cost = match self.world.task.cost {
            CostKind::Return => return_cost(&outcome, &target),
            CostKind::Landing => cost(&outcome, &target),
        };
        Stroke {
            cost: landing_cost + EXCESS_COST * demand.total(),
            outcome,
            strike,
            judged,
            demand,
        }
    }

    /// Conditions the ProMP on the ρ in `scratch` and plays it over `duration`, as rallyd
    /// would: what it asks of the arm beyond its limits (infinite when the ProMP cannot be
    /// conditioned).
    fn demand(&self, scratch: &mut Scratch, duration: f64) -> Demand {
        let dof = self.arm.dof();
        let (q, qd) = scratch.rho.split_at(dof);
        if scratch
            .conditioner
            .condition_mean(q, qd, duration, 0.0, &mut scratch.weights)
            .is_err()
        {
            return Demand {
                speed: f64::INFINITY,
                ..Demand::default()
            };
        }
        scratch.trajectory.set(&scratch.weights, duration);
        let [q, qd, qdd, peak, offset] = &mut scratch.joints;
        // Played as rallyd plays it: from the rest posture, blended into the stroke.
        scratch.trajectory.setpoint(0.0, q, qd, qdd);
        for ((offset, rest), start) in offset.iter_mut().zip(&self.world.rest).zip(q.iter()) {
            *offset = rest - start;
        }
        peak.fill(0.0);
        let mut out_of_range = 0.0f64;
        let (dynamics, torque, peak_torque) = (
            &mut scratch.dynamics,
            &mut scratch.torque,
            &mut scratch.peak_torque,
        );
        peak_torque.fill(0.0);
        let hit = self.hit_phase * duration;
        for k in 0..=FEASIBILITY_SAMPLES {
            let t = hit * k as f64 / FEASIBILITY_SAMPLES as f64;
            scratch.trajectory.setpoint(t, q, qd, qdd);
            StartBlend::RALLYD.apply(t, duration, offset, q, qd, qdd);
            for (peak, v) in peak.iter_mut().zip(qd.iter()) {
                *peak = peak.max(v.abs());
            }
            for (q, (lower, upper)) in q.iter().zip(&self.ranges) {
                out_of_range = out_of_range.max((lower - q).max(q - upper));
            }
            self.arm
                .inverse_dynamics(q, qd, qdd, &Vector3::zeros(), dynamics, torque);
            for (peak, tau) in peak_torque.iter_mut().zip(torque.iter()) {
                *peak = peak.max(tau.abs());
            }
        }
        let speed: f64 = peak
            .iter()
            .zip(&self.velocity_limits)
            .map(|(peak, limit)| (peak / limit - 1.0).max(0.0))
            .sum();
        let torque: f64 = peak_torque
            .iter()
            .zip(&self.arm.joints)
            .map(|(torque, joint)| (torque / joint.effort - 1.0).max(0.0))
            .sum();
        Demand {
            speed,
            torque,
            range: out_of_range.max(0.0),
        }
    }

    fn take_scratch(&self) -> Scratch {
        let pooled = self.scratch.lock().ok().and_then(|mut pool| pool.pop());
        pooled.unwrap_or_else(|| {
            let dof = self.arm.dof();
            Scratch {
                conditioner: self.conditioner.clone(),
                trajectory: self.trajectory.clone(),
                bounds: MetaParameterBounds::new(dof),
                rho: vec![0.0; 2 * dof],
                weights: vec![0.0; self.trajectory.weights().len()],
                joints: std::array::from_fn(|_| vec![0.0; dof]),
                dynamics: DynamicsScratch::new(&self.arm),
                torque: vec![0.0; dof],
                peak_torque: vec![0.0; dof],
            }
        })
    }
}

impl Task for HittingTask {
    fn context_dim(&self) -> usize {
        CONTEXT_DIM
    }

    /// A throw of the launcher's distribution, its true crossing of the hitting plane,
    /// T from the configured range and τ_des from the targets.
    fn sample_context(&self, rng: &mut SmallRng, out: &mut [f64]) {
        let throw = self
            .world
            .throws
            .sample(&self.flight, self.world.ball.drag, rng);
        let at_plane = self.flight.with_spin(throw.spin).propagate(
            &throw.launch.to_vector(),
            throw.flight_time,
            0.01,
        );
        out[..6].copy_from_slice(&at_plane.as_slice()[..6]);
        out[SPIN_INDICES].copy_from_slice(throw.spin.as_slice());
        let [lo, hi] = self.world.task.horizon;
        out[6] = if hi > lo {
            rng.random_range(lo..=hi)
        } else {
            lo
        };
        let [x, y, _] = self.world.task.target;
        let [dx, dy] = self.world.task.target_spread;
        let mut around = |centre: f64, spread: f64| {
            if spread > 0.0 {
                rng.random_range(centre - spread..=centre + spread)
            } else {
                centre
            }
        };
        out[TARGET_INDICES.start] = around(x, dx);
        out[TARGET_INDICES.start + 1] = around(y, dy);
    }

    fn rollout(&self, context: &[f64], theta: &[f64], _rng: &mut SmallRng) -> f64 {
        -self.evaluate(context, theta).cost
    }

    /// A stroke the arm plays as planned: no joint too fast, no motor past its torque
    /// limit, no joint out of its range on the way to the hit.
    fn admissible(&self, context: &[f64], theta: &[f64]) -> bool {
        self.evaluate(context, theta).demand.total() == 0.0
    }
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    /// The shipped arm, racket and ProMP in the nominal world.
    pub(in crate::hitting) fn task() -> HittingTask {
        task_in(world()).unwrap()
    }

    /// The nominal world is the task itself, stroke for stroke; more drag lands the
    /// prior's return shorter (a physical law: drag only takes speed away), and a racket
    /// pitched off sends it elsewhere.
    #[test]
    fn a_world_unlike_the_model_changes_the_strokes_as_its_physics_says() {
        use crate::scene::WorldConfig;
        use rand::SeedableRng;
        let task = task();
        let same = task.unlike_the_model(&WorldConfig::default()).unwrap();
        let draggy = task
            .unlike_the_model(&WorldConfig {
                drag_factor: 1.5,
                ..WorldConfig::default()
            })
            .unwrap();
        let tilted = task
            .unlike_the_model(&WorldConfig {
                racket_tilt_deg: [0.0, 3.0, 0.0],
                ..WorldConfig::default()
            })
            .unwrap();
        let mut rng = SmallRng::seed_from_u64(9);
        let (mut s, mut theta) = ([0.0; CONTEXT_DIM], vec![0.0; task.action_dim()]);
        let mut compared = 0;
        for _ in 0..20 {
            task.sample_context(&mut rng, &mut s);
            if task.model(&s, &mut theta).is_err() {
                continue;
            }
            let nominal = task.evaluate(&s, &theta);
            assert_eq!(same.evaluate(&s, &theta).outcome, nominal.outcome);
            let (Some(here), Some(there), Some(off)) = (
                nominal.outcome.landing,
                draggy.evaluate(&s, &theta).outcome.landing,
                tilted.evaluate(&s, &theta).outcome.landing,
            ) else {
                continue;
            };
            let from_racket = |l: Vector3<f64>| (l - nominal.outcome.racket_at_hit).xy().norm();
            assert!(
                from_racket(there) < from_racket(here) - 0.05,
                "{here} {there}"
            );
            assert!((off - here).norm() > 0.05, "{here} {off}");
            compared += 1;
        }
        assert!(compared >= 10, "{compared} of 20 compared");
    }

    fn task_in(world: HittingWorld) -> Result<HittingTask, TaskError> {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let urdf = std::fs::read_to_string(root.join("config/wam7.urdf")).unwrap();
        let promp: ProMp =
            serde_json::from_str(&std::fs::read_to_string(root.join("config/promp.json")).unwrap())
                .unwrap();
        HittingTask::new(world, &urdf, &promp)
    }

    fn world() -> HittingWorld {
        HittingWorld {
            throws: ThrowDistribution {
                plane_x: 0.6,
                area_center: [0.0, 1.1],
                ..ThrowDistribution::default()
            },
            ball: BallProperties::TABLE_TENNIS,
            gravity: 9.81,
            restitution: 0.8,
            friction: 0.3,
            mount: [0.0, 0.0, 1.3],
            rest: crate::robot::REST.to_vec(),
            court: Court::default(),
            task: TaskConfig::default(),
        }
    }

    /// A launcher's ball and the contact-aware prior's θ for it.
    fn modelled(task: &HittingTask, seed: u64) -> ([f64; CONTEXT_DIM], [f64; 14]) {
        use rand::SeedableRng;
        let mut rng = SmallRng::seed_from_u64(seed);
        let mut context = [0.0; CONTEXT_DIM];
        task.sample_context(&mut rng, &mut context);
        context[TARGET_INDICES].copy_from_slice(&[5.35, 0.3]);
        let mut theta = [0.0; 14];
        task.model(&context, &mut theta).expect("a plan");
        (context, theta)
    }

    /// The prior's stroke, played through the fast task, returns the ball onto τ_des
    /// whenever the arm can play it as planned (within the ProMP's ±`WIDTH` σ, no limit
    /// passed): its landing cost is the L1 distance there and nothing else.
    #[test]
    fn the_priors_stroke_returns_the_ball_to_its_target() {
        let task = task();
        let mut played = 0;
        for seed in 0..40 {
            let (context, theta) = modelled(&task, seed);
            let stroke = task.evaluate(&context, &theta);
            let clamped = theta.iter().any(|t| t.abs() > 6.0);
            if clamped || stroke.demand.total() > 0.0 {
                continue;
            }
            played += 1;
            assert!(task.admissible(&context, &theta));
            assert!(stroke.returned(), "{seed}: {:?}", stroke.judged);
            let landing = stroke.outcome.landing.expect("a landing");
            let target = task.target_of(&context);
            assert!(
                (landing - target).xy().norm() < 0.05,
                "{seed}: {landing} vs {target}"
            );
            let miss = (stroke.outcome.ball_at_hit - stroke.outcome.racket_at_hit)
                .abs()
                .sum();
            let expected = 100.0 * miss + (target - landing).abs().sum();
            assert!((stroke.cost - expected).abs() < 1e-9);
        }
        assert!(played >= 10, "{played} of 40 strokes playable");
    }

    #[test]
    fn a_ball_beside_the_racket_is_missed_and_costs_its_distance() {
        let task = task();
        let (mut context, theta) = modelled(&task, 1);
        context[1] += 0.3;
        let stroke = task.evaluate(&context, &theta);
        assert!(!stroke.hit() && !stroke.returned());
        let miss = (stroke.outcome.ball_at_hit - stroke.outcome.racket_at_hit)
            .abs()
            .sum();
        assert!(miss > 0.3);
        assert!(
            (stroke.cost - (100.0 * miss + 10.0)).abs() < 1e-9,
            "{:?}",
            stroke.demand
        );
    }

    #[test]
    fn a_stroke_too_fast_for_the_joints_is_a_miss_with_a_penalty() {
        let task = task();
        let (mut context, theta) = modelled(&task, 2);
        // The same stroke in a fifth of the time asks five times the joint speeds.
        context[6] /= 5.0;
        let stroke = task.evaluate(&context, &theta);
        assert!(stroke.demand.speed > 0.0, "{:?}", stroke.demand);
        assert!(!task.admissible(&context, &theta));
        assert!(!stroke.hit());
        assert!(stroke.cost >= 10.0 + EXCESS_COST * stroke.demand.total() - 1e-9);
    }

    /// The cost's τ_des is the context's: one stroke, two targets, the landing term moves
    /// by the difference of the L1 distances (eq. 5.5) and nothing else.
    #[test]
    fn the_cost_is_to_the_target_in_the_state() {
        let task = task();
        let (mut context, theta) = (0..40)
            .map(|seed| modelled(&task, seed))
            .find(|(c, t)| task.evaluate(c, t).returned())
            .expect("a returned ball");
        let near = task.evaluate(&context, &theta);
        let landing = near.outcome.landing.expect("a landing");
        let before = task.target_of(&context);
        context[TARGET_INDICES].copy_from_slice(&[6.0, -0.7]);
        let far = task.evaluate(&context, &theta);
        assert_eq!(far.outcome.landing, Some(landing));
        let l1 = |t: Vector3<f64>| (t - landing).abs().sum();
        let expected = l1(task.target_of(&context)) - l1(before);
        assert!((far.cost - near.cost - expected).abs() < 1e-9);
    }

    #[test]
    fn targets_are_drawn_within_their_spread() {
        use rand::SeedableRng;
        let mut world = world();
        world.task.target = [1.5, 0.2, 0.0];
        world.task.target_spread = [0.5, 0.3];
        let spread = task_in(world.clone()).unwrap();
        let mut rng = SmallRng::seed_from_u64(5);
        let mut s = [0.0; CONTEXT_DIM];
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for _ in 0..500 {
            spread.sample_context(&mut rng, &mut s);
            for k in 0..2 {
                lo[k] = lo[k].min(s[TARGET_INDICES.start + k]);
                hi[k] = hi[k].max(s[TARGET_INDICES.start + k]);
            }
        }
        // Within centre ± spread, and spanning nearly all of it.
        for (k, (c, d)) in [(1.5, 0.5), (0.2, 0.3)].into_iter().enumerate() {
            assert!(lo[k] >= c - d && hi[k] <= c + d, "{k}: {lo:?} {hi:?}");
            assert!(
                lo[k] < c - 0.95 * d && hi[k] > c + 0.95 * d,
                "{k}: {lo:?} {hi:?}"
            );
        }
        world.task.target_spread = [-0.1, 0.0];
        let refused = task_in(world).err().map(|e| e.to_string());
        assert!(refused.is_some_and(|e| e.contains("target_spread")));
    }

    #[test]
    fn contexts_cross_the_plane_inside_the_area_with_t_in_range() {
        use rand::SeedableRng;
        let task = task();
        let mut rng = SmallRng::seed_from_u64(3);
        let mut s = [0.0; CONTEXT_DIM];
        for _ in 0..200 {
            task.sample_context(&mut rng, &mut s);
            assert!((s[0] - 0.6).abs() < 1e-6, "on the plane: {s:?}");
            assert!(s[1].abs() <= 0.5 + 1e-6 && (s[2] - 1.1).abs() <= 0.25 + 1e-6);
            assert!(s[3] < 0.0, "towards the robot");
            assert!((0.6..=0.7).contains(&s[6]));
            let [x, y] = [s[TARGET_INDICES.start], s[TARGET_INDICES.start + 1]];
            assert!((x - 5.35).abs() <= 2.0 && y.abs() <= 1.75, "{x}, {y}");
        }
    }
}
