//! One tick of rallyd, with no I/O: the newest joint state and the new tracker
//! observations in, one joint command out. The EKF tracks the ball; the crossing is
//! predicted every tick; the episode runs idle → tracking → committed → swing → retract
//! → idle (or fault); every setpoint passes the safety layer. Everything is allocated in
//! `new`; a tick allocates nothing (tests/allocations.rs counts).

use nalgebra::{Isometry3, Vector3};
use rally_core::ball::Crossing;
use rally_core::estimation::{BallEstimator, BallFilter, CrossingPredictor, EstimatorConfig};
use rally_core::hitting::{CONTEXT_DIM, Committer, HitOutcome, TARGET, cost};
use rally_core::ipc::messages::{
    BallObservation, EpisodeReport, JointCommand, JointState, Phase, faults, status, to_ns,
    to_seconds,
};
use rally_core::movement::{ProMp, StartBlend, Trajectory, dsmoothstep, smoothstep};
use rally_core::policy::GaussianPolicy;
use rally_core::robot::{Arm, Frame};
use rally_core::tracking::Observation;
use rand::rngs::SmallRng;
use rand::{RngExt, SeedableRng};

use crate::config::RallydConfig;
use crate::safety::{NonFinite, Safety};

const DOF: usize = 7;

/// Why an episode ended without a swing (EpisodeReport::reason).
mod reason {
    pub const COMMITTED: u32 = 0;
    pub const OUT_OF_REACH: u32 = 1;
    pub const TRACKER_LOST: u32 = 2;
    pub const COMMIT_FAILED: u32 = 3;
}

pub struct Controller {
    config: RallydConfig,
    arm: Arm,
    head: Frame,
    mount: Isometry3<f64>,
    rest: [f64; DOF],
    filter: BallFilter,
    predictor: CrossingPredictor,
    committer: Committer,
    hit_phase: f64,
    trajectory: Trajectory,
    safety: Safety,
    rng: SmallRng,
    pub phase: Phase,
    pub faults: u32,
    pub policy_version: u64,
    pub episodes: u64,
    /// Commits so far (the tick that commits increments it).
    pub commits: u64,
    sequence: u64,
    /// The newest observation drained, whatever became of it (for latency tracing).
    observation_sequence: u64,
    last_observation: f64,
    /// Observations of a ball let go are ignored until then.
    ignore_until: f64,
    /// This ball's T: the time before the crossing at which to commit, s.
    horizon: f64,
    swing_start: f64,
    swing_duration: f64,
    start_offset: [f64; DOF],
    hit_recorded: bool,
    min_x_after_hit: f64,
    retract_from: [f64; DOF],
    retract_start: f64,
    report: EpisodeReport,
    /// τ_des of the next commit, x and y on the floor (z is the config's).
    target: [f64; 2],
    /// A finished episode waiting to be published.
    pub finished: Option<EpisodeReport>,
    pub estimate: [f64; 7],
    command: JointCommand,
}

impl Controller {
    pub fn new(
        config: RallydConfig,
        urdf: &str,
        promp: &ProMp,
        policy: GaussianPolicy,
        estimator: &EstimatorConfig,
    ) -> anyhow::Result<Self> {
        let arm = Arm::from_urdf(urdf, "racket_head")?;
        let head = arm
            .frame("racket_head")
            .cloned()
            .ok_or_else(|| anyhow::anyhow!("the URDF has no racket_head"))?;
        let hit_phase = promp.hit_phase.ok_or_else(|| {
            anyhow::anyhow!("the ProMP has no hit phase (fit it with `rally promp fit`)")
        })?;
        let committer = Committer::new(promp, hit_phase, policy)?;
        let safety = Safety::new(
            &arm,
            config.control.limit_margin,
            &config.control.acceleration_limits,
            config.control.period,
        );
        let [mx, my, mz] = config.hitting.mount;
        Ok(Self {
            trajectory: promp.trajectory(&promp.mean, promp.duration),
            mount: Isometry3::translation(mx, my, mz),
            rest: std::array::from_fn(|j| config.control.rest.get(j).copied().unwrap_or(0.0)),
            filter: BallFilter::new(estimator),
            predictor: CrossingPredictor::new(estimator),
            rng: SmallRng::seed_from_u64(config.hitting.seed),
            committer,
            hit_phase,
            safety,
            arm,
            head,
            phase: Phase::Idle,
            faults: 0,
            policy_version: 1,
            episodes: 0,
            commits: 0,
            sequence: 0,
            observation_sequence: 0,
            last_observation: f64::NEG_INFINITY,
            ignore_until: f64::NEG_INFINITY,
            horizon: config.hitting.horizon[0],
            swing_start: 0.0,
            swing_duration: 1.0,
            start_offset: [0.0; DOF],
            hit_recorded: false,
            min_x_after_hit: f64::INFINITY,
            retract_from: [0.0; DOF],
            retract_start: 0.0,
            report: empty_report(),
            target: [config.hitting.target[0], config.hitting.target[1]],
            finished: None,
            estimate: [0.0; 7],
            command: JointCommand::track(0, 0, [0.0; DOF], [0.0; DOF], [0.0; DOF]),
            config,
        })
    }

    /// Swaps in `policy` as `version` and hands back the old one; only between episodes
    /// (the caller waits for `Phase::Idle`).
    pub fn set_policy(
        &mut self,
        policy: GaussianPolicy,
        version: u64,
    ) -> Result<GaussianPolicy, rally_core::hitting::CommitError> {
        let old = self.committer.set_policy(policy)?;
        self.policy_version = version;
        Ok(old)
    }

    pub fn policy(&self) -> &GaussianPolicy {
        &self.committer.policy
    }

    /// Returns the balls to `target` (x, y on the floor) from the next commit on; an
    /// episode under way keeps the target it committed for. The caller checks it
    /// ([`rally_core::hitting::valid_target`]).
    pub fn set_target(&mut self, target: [f64; 2]) {
        self.target = target;
    }

    pub fn target(&self) -> [f64; 2] {
        self.target
    }

    /// One tick at `now` (backend clock, s): `state` is the newest joint state and
    /// `stale` says it is older than the timeout on the wall clock.
    pub fn tick(
        &mut self,
        now: f64,
        state: &JointState,
        stale: bool,
        observations: &[BallObservation],
    ) -> &JointCommand {
        if stale || state.status & status::FAULT != 0 {
            self.faults |= if stale {
                faults::BACKEND_STALE
            } else {
                faults::BACKEND_FAULT
            };
            self.abandon_swing();
            self.phase = Phase::Fault;
            return self.hold(state);
        }
        if self.phase == Phase::Fault {
            // The backend is back: go home from wherever the arm is.
            self.faults = 0;
            self.start_retract(now, &state.q);
        }
        self.observe(observations);
        let mut q = self.rest;
        let (mut qd, mut qdd) = ([0.0; DOF], [0.0; DOF]);
        match self.phase {
            Phase::Idle | Phase::Tracking => self.track_and_maybe_commit(now, state),
            _ => {}
        }
        match self.phase {
            Phase::Committed | Phase::Swing => {
                self.phase = Phase::Swing;
                let t = now - self.swing_start;
                if t >= self.swing_duration {
                    let end = self.command.q;
                    self.start_retract(now, &end);
                } else {
                    self.trajectory.setpoint(t, &mut q, &mut qd, &mut qdd);
                    // The setpoint starts where the arm is.
                    StartBlend::RALLYD.apply(
                        t,
                        self.swing_duration,
                        &self.start_offset,
                        &mut q,
                        &mut qd,
                        &mut qdd,
                    );
                    if !self.hit_recorded && t >= self.hit_phase * self.swing_duration {
                        self.record_hit(state);
                    }
                }
            }
            _ => {}
        }
        if self.phase == Phase::Retract {
            let s = ((now - self.retract_start) / self.config.control.retract_time).min(1.0);
            for j in 0..DOF {
                let span = self.rest[j] - self.retract_from[j];
                q[j] = self.retract_from[j] + span * smoothstep(s);
                qd[j] = span * dsmoothstep(s) / self.config.control.retract_time;
            }
            if s >= 1.0 {
                self.finish_episode();
                self.phase = Phase::Idle;
            }
        }
        self.sequence += 1;
        match self.safety.filter(&mut q, &mut qd, &mut qdd) {
            Ok(()) => {
                self.command = JointCommand::track(self.sequence, state.timestamp_ns, q, qd, qdd);
                self.command.observation_sequence = self.observation_sequence;
                &self.command
            }
            Err(NonFinite) => {
                self.faults |= faults::NON_FINITE_SETPOINT;
                self.abandon_swing();
                self.phase = Phase::Fault;
                self.hold(state)
            }
        }
    }

    fn hold(&mut self, state: &JointState) -> &JointCommand {
        self.sequence += 1;
        self.command = JointCommand::track(
            self.sequence,
            state.timestamp_ns,
            state.q,
            [0.0; DOF],
            [0.0; DOF],
        );
        self.command.mode = rally_core::ipc::messages::CommandMode::Hold as u32;
        self.command.observation_sequence = self.observation_sequence;
        self.safety.reset(&state.q);
        &self.command
    }

    fn observe(&mut self, observations: &[BallObservation]) {
        for o in observations {
            self.observation_sequence = self.observation_sequence.max(o.sequence);
            let t = to_seconds(o.timestamp_ns);
            let swinging = matches!(self.phase, Phase::Swing | Phase::Retract | Phase::Committed);
            if t <= self.last_observation || (t < self.ignore_until && !swinging) {
                continue;
            }
            let p = Vector3::from(o.position);
            if !p.iter().all(|v| v.is_finite()) {
                continue;
            }
            self.last_observation = t;
            if matches!(self.phase, Phase::Swing | Phase::Retract) && t < self.ignore_until {
                if !self.hit_recorded {
                    continue;
                }
                // After the hit: a ball that turns back towards +x was hit.
                self.min_x_after_hit = self.min_x_after_hit.min(p.x);
                if p.x > self.min_x_after_hit + 0.05 {
                    self.report.hit = 1;
                }
                if self.report.hit == 1 && self.report.has_landing == 0 && p.z < 0.05 {
                    self.report.has_landing = 1;
                    self.report.landing = p.into();
                }
                continue;
            }
            // The next ball may be tracked while the arm retracts; a ball on or near the
            // floor (the last one rolling) is no incoming ball and would only hold the
            // filter while the next one flies.
            if p.z < self.config.hitting.track_above {
                continue;
            }
            if matches!(self.phase, Phase::Idle | Phase::Tracking | Phase::Retract) {
                let _ = self.filter.observe(&Observation::new(t, p));
            }
        }
    }

    fn track_and_maybe_commit(&mut self, now: f64, state: &JointState) {
        let Some(estimate) = self.filter.estimate() else {
            self.phase = Phase::Idle;
            self.estimate = [0.0; 7];
            return;
        };
        self.estimate = estimate.x.into();
        if self.phase == Phase::Idle {
            // A new ball: its T.
            let [lo, hi] = self.config.hitting.horizon;
            self.horizon = if hi > lo {
                self.rng.random_range(lo..=hi)
            } else {
                lo
            };
        }
        self.phase = Phase::Tracking;
        if now - self.last_observation > self.config.control.tracker_timeout {
            self.let_go(reason::TRACKER_LOST, now, None);
            return;
        }
        // The crossing alone, no covariance: this runs every tracking tick.
        let Some(crossing) = self
            .predictor
            .hitting_mean(&estimate, self.config.hitting.plane_x)
        else {
            // On or past the plane already.
            self.let_go(reason::OUT_OF_REACH, now, None);
            return;
        };
        let to_go = crossing.time - now;
        let (hitting, predictor) = (&self.config.hitting, &self.predictor);
        // The crossing's σ in the plane (with its covariance), for a timing that asks.
        let plane_sigma = || predictor.hitting_sigma(&estimate, hitting.plane_x);
        if !hitting
            .timing
            .commit_now(hitting.horizon, self.horizon, to_go, plane_sigma)
        {
            return;
        }
        if to_go < 0.5 * self.horizon {
            // Tracked too late to swing in time.
            self.let_go(reason::OUT_OF_REACH, now, Some(&crossing));
            return;
        }
        if !self.reachable(&crossing) {
            self.let_go(reason::OUT_OF_REACH, now, Some(&crossing));
            return;
        }
        let duration = to_go / self.hit_phase;
        let explore = self.config.hitting.explore;
        match self.committer.commit(
            &crossing,
            to_go,
            self.target,
            duration,
            explore,
            &mut self.rng,
        ) {
            Ok(weights) => {
                self.trajectory.set(weights, duration);
                let (mut q0, mut qd0, mut qdd0) = ([0.0; DOF], [0.0; DOF], [0.0; DOF]);
                self.trajectory.setpoint(0.0, &mut q0, &mut qd0, &mut qdd0);
                for ((offset, q), start) in self.start_offset.iter_mut().zip(&state.q).zip(&q0) {
                    *offset = q - start;
                }
                self.swing_start = now;
                self.swing_duration = duration;
                self.hit_recorded = false;
                self.min_x_after_hit = f64::INFINITY;
                self.begin_report(now, &crossing, reason::COMMITTED);
                self.report.committed = 1;
                self.commits += 1;
                self.phase = Phase::Committed;
                // This ball's later observations only tell whether it was hit; the
                // filter starts afresh for the next one.
                self.filter.reset();
                self.ignore_until = crossing.time + 0.6;
            }
            Err(_) => self.let_go(reason::COMMIT_FAILED, now, Some(&crossing)),
        }
    }

    fn reachable(&self, crossing: &Crossing) -> bool {
        let h = &self.config.hitting;
        let c = crossing.position;
        (c.y - h.area_center[0]).abs() <= 0.5 * h.area_size[0]
            && (c.z - h.area_center[1]).abs() <= 0.5 * h.area_size[1]
    }

    /// Lets this ball go: reports why (if it was coming at all) and ignores it until it
    /// must be gone.
    fn let_go(&mut self, why: u32, now: f64, crossing: Option<&Crossing>) {
        match crossing {
            Some(c) => {
                self.begin_report(now, c, why);
                // Until it is past the plane (and so no incoming ball), not longer: the
                // next ball may be on its way (a second here made the next three balls
                // come too late to swing at, one after another).
                self.ignore_until = c.time + 0.2;
                self.finish_episode();
            }
            // A ball that never heads for the plane (or a lost track) is no episode; a
            // moment's pause, not longer: the next ball may be in the air already.
            None => self.ignore_until = now + 0.1,
        }
        self.filter.reset();
        self.phase = Phase::Idle;
    }

    fn begin_report(&mut self, now: f64, crossing: &Crossing, why: u32) {
        let mut report = empty_report();
        report.timestamp_ns = to_ns(now);
        report.reason = why;
        report.policy_version = self.policy_version;
        report.predicted_time_ns = to_ns(crossing.time);
        report.predicted_position = crossing.position.into();
        report.context = self.committer.context;
        if why == reason::COMMITTED {
            report.theta.copy_from_slice(&self.committer.theta[..14]);
            report.rho.copy_from_slice(&self.committer.rho[..14]);
        }
        self.report = report;
    }

    fn record_hit(&mut self, state: &JointState) {
        self.hit_recorded = true;
        let head = self.arm.pose(&state.q, &self.head).translation.vector;
        let racket = self.mount * nalgebra::Point3::from(head);
        self.report.racket_at_hit = racket.coords.into();
        // The ball where it was predicted at the commit: the filter was reset then, so
        // what it tracks now is the next ball, if any.
        self.report.ball_at_hit = self.report.predicted_position;
    }

    fn start_retract(&mut self, now: f64, from: &[f64; DOF]) {
        self.retract_from = *from;
        self.retract_start = now;
        self.phase = Phase::Retract;
    }

    fn abandon_swing(&mut self) {
        if matches!(self.phase, Phase::Committed | Phase::Swing) {
            self.finish_episode();
        }
    }

    fn finish_episode(&mut self) {
        // The target this episode committed for (the next one's if it never did).
        let [x, y] = if self.report.committed == 1 {
            [
                self.report.context[TARGET.start],
                self.report.context[TARGET.start + 1],
            ]
        } else {
            self.target
        };
        let target = Vector3::new(x, y, self.config.hitting.target[2]);
        let outcome = HitOutcome {
            ball_at_hit: Vector3::from(self.report.ball_at_hit),
            racket_at_hit: Vector3::from(self.report.racket_at_hit),
            landing: (self.report.has_landing == 1).then(|| Vector3::from(self.report.landing)),
        };
        self.report.cost = cost(&outcome, &target);
        self.episodes += 1;
        self.report.sequence = self.episodes;
        self.finished = Some(self.report);
        self.report = empty_report();
    }
}

fn empty_report() -> EpisodeReport {
    EpisodeReport {
        sequence: 0,
        timestamp_ns: 0,
        committed: 0,
        reason: 0,
        policy_version: 0,
        context: [0.0; CONTEXT_DIM],
        theta: [0.0; 14],
        rho: [0.0; 14],
        predicted_time_ns: 0,
        predicted_position: [0.0; 3],
        ball_at_hit: [0.0; 3],
        racket_at_hit: [0.0; 3],
        hit: 0,
        has_landing: 0,
        landing: [0.0; 3],
        cost: 0.0,
    }
}
