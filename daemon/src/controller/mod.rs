//! One tick of rallyd's control, with no I/O: a checked joint state and the new checked
//! observations in, a setpoint out. The EKF tracks the ball; the crossing is predicted
//! every tick; the episode runs idle → tracking → swing → retract → idle (or held);
//! every setpoint passes the safety layer. Everything is allocated in `new`; a tick
//! allocates nothing (tests/allocations.rs counts).

mod episode;
mod lag;
mod reaim;
mod report;
mod state;

use std::cell::OnceCell;

use nalgebra::{Isometry3, Point3, Vector3};
use rally_core::ball::Crossing;
use rally_core::estimation::{
    BallEstimator, ChosenFilter, CrossingPredictor, EstimatorConfig, LearnedDragPrior,
};
use rally_core::hitting::{CONTEXT_DIM, Committer, context};
use rally_core::movement::{Handover, ProMp, StartBlend, Trajectory, dsmoothstep, smoothstep};
use rally_core::policy::GaussianPolicy;
use rally_core::robot::{Arm, DOF, Frame, RACKET_HEAD};
use rally_core::tracking::Observation;
use rally_ipc::messages::{BallObservation, EpisodeReason, EpisodeReport, JointState, Phase};
use rally_ipc::{to_ns, to_seconds};
use rand::RngExt;

use self::episode::{Episode, Pending, Retract, Swing, Watch};
use self::lag::CommandLag;
pub use self::report::Finished;
use self::state::State;
use crate::config::RallydConfig;
use crate::safety::{Limits, NonFinite, Safety};

/// Observations of a hit ball its flight is judged from: 0.5 s of a 120 Hz tracker.
const OUTGOING_OBSERVATIONS: usize = 60;

/// q, q̇, q̈ of one tick.
pub type Setpoint = ([f64; DOF], [f64; DOF], [f64; DOF]);

/// Why rallyd cannot start with what it was given.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    #[error("the robot: {0}")]
    Robot(#[from] rally_core::robot::ModelError),
    #[error("the robot has {0} joints; rallyd drives {DOF}")]
    Joints(usize),
    #[error("the URDF has no {RACKET_HEAD} frame")]
    NoRacketHead,
    #[error("the ProMP has {0} joints; the robot has {DOF}")]
    ProMpJoints(usize),
    #[error("the ProMP has no hit phase (fit it with `rally promp fit`)")]
    NoHitPhase,
    #[error("the policy: {0}")]
    Policy(#[from] rally_core::hitting::CommitError),
    #[error(
        "control.rest[{joint}] = {value} rad is outside joint {joint}'s range less the margin, [{lower}, {upper}]"
    )]
    Rest {
        joint: usize,
        value: f64,
        lower: f64,
        upper: f64,
    },
}

/// rallyd's control: the fixed set-up (config, arm, rest), the state it carries
/// between ticks, and its parts — the estimators, the committer and the safety layer.
pub struct Controller {
    config: RallydConfig,
    arm: Arm,
    head: Frame,
    mount: Isometry3<f64>,
    rest: [f64; DOF],
    hit_phase: f64,
    state: State,
    filter: ChosenFilter,
    /// The hit ball on its way out, tracked from the first sign it was hit: its flight,
    /// judged against the court, says whether it was returned.
    outgoing: ChosenFilter,
    predictor: CrossingPredictor,
    /// The drag the last balls' tracks ended with: the next track's prior.
    drag_prior: LearnedDragPrior,
    /// How late the arm follows the setpoints: the strokes are played that much early.
    lag: CommandLag,
    committer: Committer,
    /// The stroke being played (its weights rewritten at each commit).
    trajectory: Trajectory,
    safety: Safety,
    /// Episodes finished this tick, handed out with its output.
    finished: Finished,
}

impl Controller {
    /// Checks that arm, ProMP, policy and config fit together, and sets everything up.
    pub fn new(
        config: RallydConfig,
        urdf: &str,
        promp: &ProMp,
        policy: GaussianPolicy,
        estimator: &EstimatorConfig,
    ) -> Result<Self, StartError> {
        let arm = Arm::from_urdf(urdf, RACKET_HEAD)?;
        if arm.dof() != DOF {
            return Err(StartError::Joints(arm.dof()));
        }
        let head = arm
            .frame(RACKET_HEAD)
            .cloned()
            .ok_or(StartError::NoRacketHead)?;
        if promp.dof() != DOF {
            return Err(StartError::ProMpJoints(promp.dof()));
        }
        let hit_phase = promp.hit_phase.ok_or(StartError::NoHitPhase)?;
        let committer = Committer::new(promp, hit_phase, policy)?;
        let c = &config.control;
        let limits = Limits::of(&arm, c.limit_margin, &c.acceleration_limits, &c.jerk_limits);
        let rest: [f64; DOF] = std::array::from_fn(|j| c.rest[j]);
        for (joint, value) in rest.iter().enumerate() {
            let (lower, upper) = (limits.lower[joint], limits.upper[joint]);
            if !(lower..=upper).contains(value) {
                return Err(StartError::Rest {
                    joint,
                    value: *value,
                    lower,
                    upper,
                });
            }
        }
        let [mx, my, mz] = config.hitting.mount;
        Ok(Self {
            trajectory: promp.trajectory(&promp.mean, promp.duration),
            mount: Isometry3::translation(mx, my, mz),
            safety: Safety::new(limits, c.period, &rest, &arm, c.stop_torque_share),
            rest,
            filter: ChosenFilter::new(config.estimator.filter, estimator),
            outgoing: ChosenFilter::new(config.estimator.filter, estimator),
            predictor: CrossingPredictor::new(estimator),
            drag_prior: LearnedDragPrior::new(estimator.drag_prior),
            lag: CommandLag::new(c.period, c.lead_commands),
            state: State::new(
                [config.hitting.target[0], config.hitting.target[1]],
                config.hitting.seed,
            ),
            committer,
            hit_phase,
            arm,
            head,
            finished: Finished::new(),
            config,
        })
    }

    pub fn phase(&self) -> Phase {
        self.state.episode.phase()
    }

    /// Whether the controller is held (at start, or in a fault) and must [`Self::resume`].
    pub fn is_held(&self) -> bool {
        matches!(self.state.episode, Episode::Held)
    }

    /// The config it was built with.
    pub fn config(&self) -> &RallydConfig {
        &self.config
    }

    /// The arm it drives.
    pub fn arm(&self) -> &Arm {
        &self.arm
    }

    /// Whether rallyd may stop now: no swing or retract under way (at rest, tracking a
    /// ball, or held).
    pub fn may_stop(&self) -> bool {
        matches!(
            self.state.episode,
            Episode::Idle | Episode::Tracking { .. } | Episode::Held
        )
    }

    /// Whether a policy can be swapped in now: between episodes (at rest or held).
    pub fn between_episodes(&self) -> bool {
        matches!(self.state.episode, Episode::Idle | Episode::Held)
    }

    /// Swaps in `policy` as `version` and hands back the old one; only between episodes
    /// (the caller checks [`Self::between_episodes`]).
    pub fn set_policy(
        &mut self,
        policy: GaussianPolicy,
        version: u64,
    ) -> Result<GaussianPolicy, rally_core::hitting::CommitError> {
        let old = self.committer.set_policy(policy)?;
        self.state.policy_version = version;
        Ok(old)
    }

    pub fn policy(&self) -> &GaussianPolicy {
        &self.committer.policy
    }

    pub fn policy_version(&self) -> u64 {
        self.state.policy_version
    }

    /// Returns the balls to `target` (x, y on the floor) from the next commit on; an
    /// episode under way keeps the target it committed for. The caller checks it
    /// ([`rally_core::hitting::valid_target`]).
    pub fn set_target(&mut self, target: [f64; 2]) {
        self.state.target = target;
    }

    pub fn target(&self) -> [f64; 2] {
        self.state.target
    }

    pub fn episodes(&self) -> u64 {
        self.state.counts.episodes
    }

    pub fn returned(&self) -> u64 {
        self.state.counts.returned
    }

    pub fn commits(&self) -> u64 {
        self.state.counts.commits
    }

    /// Strokes under way aimed anew at a moved crossing.
    pub fn reaims(&self) -> u64 {
        self.state.counts.reaims
    }

    pub fn estimate(&self) -> [f64; 7] {
        self.state.estimate
    }

    /// The drag prior the next track starts from, mean and σ, 1/m (the estimator
    /// config's unless `[estimator] learn_drag` has taught it).
    pub fn drag_prior(&self) -> [f64; 2] {
        let prior = self.drag_prior.prior();
        [prior.mean, prior.sigma]
    }

    /// How many balls that prior is taken from (0: the estimator config's).
    pub fn drag_prior_balls(&self) -> u64 {
        self.drag_prior.balls() as u64
    }

    /// How late the arm follows rallyd's setpoints, s, as its swings told (NaN before
    /// one has), and from how many swings.
    pub fn command_lag(&self) -> (f64, u64) {
        (self.lag.lag(), self.lag.swings() as u64)
    }

    /// The spin the estimate flies with, rad/s (NaN when not tracking).
    pub fn spin(&self) -> [f64; 3] {
        self.state.spin
    }

    pub fn observation_sequence(&self) -> u64 {
        self.state.observation_sequence
    }

    /// The episode reports finished since the last call (a tick's: the step takes
    /// them with every tick's output).
    pub fn take_finished(&mut self) -> Finished {
        std::mem::take(&mut self.finished)
    }

    /// A fault stops the arm: the episode under way ends — a tracked ball is let go with
    /// the `fault` reason (and not tracked again: one ball, one report), a swing's open
    /// report goes out as it is — and the stop starts from `measured` (the arm's newest
    /// state, when it is fresh) or else from the last setpoint. [`Self::brake`] then
    /// gives the stop's setpoints until [`Self::stopped`].
    pub fn stop(&mut self, now: f64, measured: Option<&JointState>) {
        self.finish_pending();
        match self.state.episode {
            Episode::Tracking { .. } => {
                if let Some(crossing) = self.predicted_crossing() {
                    self.report_let_go(EpisodeReason::Fault, now, &crossing);
                    self.state.ignore_until = crossing.time + self.config.episode.let_go_pause;
                }
            }
            Episode::Swing(swing) => {
                let mut report = swing.report;
                report.reason = EpisodeReason::Fault as u32;
                self.finish(report, &swing.watch);
            }
            _ => {}
        }
        self.lag.interrupt();
        self.safety
            .start_stop(measured.map(|state| (&state.q, &state.qd)));
        self.filter.reset();
        self.state.estimate = [f64::NAN; 7];
        self.state.spin = [f64::NAN; 3];
        self.state.episode = Episode::Held;
    }

    /// The next setpoint of the stop: braked within the limits from the last.
    pub fn brake(&mut self) -> Setpoint {
        let (mut q, mut qd, mut qdd) = ([0.0; DOF], [0.0; DOF], [0.0; DOF]);
        self.safety.brake(&mut q, &mut qd, &mut qdd);
        (q, qd, qdd)
    }

    /// Whether the stop has brought the setpoints to rest.
    pub fn stopped(&self) -> bool {
        self.safety.at_rest()
    }

    /// Starts again from the arm as measured (the first state, or the first after a
    /// fault): the safety layer is seeded with it, and the arm goes back to rest from
    /// there — at once when it is already there.
    pub fn resume(&mut self, now: f64, state: &JointState) {
        self.safety.reset(&state.q, &state.qd);
        let tolerance = self.config.episode.rest_tolerance;
        let at_rest = state
            .q
            .iter()
            .zip(&self.rest)
            .all(|(q, rest)| (q - rest).abs() <= tolerance);
        self.state.episode = if at_rest {
            Episode::Idle
        } else {
            self.retract_from(now, &state.q)
        };
    }

    /// One tick at `now` (backend clock, s) with the arm at `state` and the observations
    /// taken in since the last tick; never while held (see [`Self::resume`]).
    pub fn tick(
        &mut self,
        now: f64,
        state: &JointState,
        observations: &[BallObservation],
    ) -> Result<Setpoint, NonFinite> {
        if let Episode::Swing(swing) = &mut self.state.episode {
            swing.first_tick = false;
            if !swing.hit_recorded {
                self.lag.measured(state.sequence, &state.q);
            }
        }
        let fresh = self.observe(observations);
        if let Some(pending) = &self.state.pending
            && (now >= pending.until || pending.report.seen_landing().is_some())
        {
            self.finish_pending();
        }
        if matches!(self.state.episode, Episode::Idle | Episode::Tracking { .. }) {
            self.track_and_maybe_commit(now, state);
        }
        if fresh {
            self.maybe_reaim(now);
        }
        let (mut q, mut qd, mut qdd) = (self.rest, [0.0; DOF], [0.0; DOF]);
        if let Episode::Swing(swing) = self.state.episode {
            let t = self.stroke_time(&swing, now);
            if t >= swing.duration {
                self.lag.swing_ended();
                self.state.pending = Some(Pending {
                    report: swing.report,
                    watch: swing.watch,
                    until: self.state.ignore_until,
                });
                self.state.episode = self.retract_from(now, &self.safety.last_position());
            } else {
                self.stroke_setpoint(&swing, t, &mut q, &mut qd, &mut qdd);
                if !swing.hit_recorded && now >= swing.hit_time {
                    self.record_hit(state, swing.hit_time);
                }
            }
        }
        if let Episode::Retract(retract) = self.state.episode {
            let s = (now - retract.start) / retract.duration;
            for j in 0..DOF {
                let span = self.rest[j] - retract.from[j];
                q[j] = retract.from[j] + span * smoothstep(s);
                qd[j] = span * dsmoothstep(s) / retract.duration;
                qdd[j] = if (0.0..=1.0).contains(&s) {
                    span * (6.0 - 12.0 * s) / (retract.duration * retract.duration)
                } else {
                    0.0
                };
            }
            if s >= 1.0 {
                self.state.episode = Episode::Idle;
            }
        }
        self.safety.filter(&mut q, &mut qd, &mut qdd)?;
        self.lag.sent(&q);
        Ok((q, qd, qdd))
    }

    /// Where in its stroke a swing's setpoint is at `now`: the command path's lag ahead
    /// of the plan, so that the arm is where the plan puts it at the plan's time.
    fn stroke_time(&self, swing: &Swing, now: f64) -> f64 {
        now - swing.start + self.lag.lead()
    }

    /// The swing's setpoint `t` s into its stroke: the stroke, started where the arm
    /// was and handed over from the stroke before the last re-aim.
    fn stroke_setpoint(
        &mut self,
        swing: &Swing,
        t: f64,
        q: &mut [f64; DOF],
        qd: &mut [f64; DOF],
        qdd: &mut [f64; DOF],
    ) {
        self.trajectory.setpoint(t, q, qd, qdd);
        StartBlend::RALLYD.apply(t, swing.duration, &swing.offset, q, qd, qdd);
        swing.handover.apply(t, q, qd, qdd);
    }

    /// A retract from `from` to rest, long enough that no joint needs more than half its
    /// speed limit (the smoothstep peaks at 1.5 times its mean speed).
    fn retract_from(&self, now: f64, from: &[f64; DOF]) -> Episode {
        let limits = self.safety.limits();
        let needed = (0..DOF)
            .map(|j| 1.5 * (self.rest[j] - from[j]).abs() / (0.5 * limits.velocity[j]))
            .fold(self.config.control.retract_time, f64::max);
        Episode::Retract(Retract {
            from: *from,
            start: now,
            duration: needed,
        })
    }

    /// Takes the tick's observations; whether the filter accepted a new one.
    fn observe(&mut self, observations: &[BallObservation]) -> bool {
        let mut fresh = false;
        for o in observations {
            self.state.observation_sequence = self.state.observation_sequence.max(o.sequence);
            let t = to_seconds(o.timestamp_ns);
            let p = Vector3::from(o.position);
            if t < self.state.ignore_until {
                fresh |= self.watch_committed_ball(t, &p);
                continue;
            }
            // A ball on or near the floor (the last one rolling) is no incoming ball and
            // would only hold the filter while the next one flies.
            if p.z < self.config.hitting.track_above {
                continue;
            }
            if matches!(
                self.state.episode,
                Episode::Idle | Episode::Tracking { .. } | Episode::Retract(_)
            ) {
                fresh |= self.filter.observe(&Observation::new(t, p)).is_ok();
            }
        }
        (self.state.estimate, self.state.spin) = match self.filter.estimate() {
            Some(estimate) if !matches!(self.state.episode, Episode::Held) => {
                (estimate.x.into(), estimate.omega().into())
            }
            _ => ([f64::NAN; 7], [f64::NAN; 3]),
        };
        fresh
    }

    /// An observation of the ball swung at: before the hitting time the filter keeps
    /// tracking it (the ball at the hit is the filter's); after it, it tells whether the
    /// ball was hit and where it landed. Whether the filter took it.
    fn watch_committed_ball(&mut self, t: f64, p: &Vector3<f64>) -> bool {
        if let Episode::Swing(swing) = &self.state.episode
            && !swing.hit_recorded
        {
            return self.filter.observe(&Observation::new(t, *p)).is_ok();
        }
        let (turnback, landing_height) = (
            self.config.episode.turnback,
            self.config.episode.landing_height,
        );
        let net_x = self.config.court.net_x;
        let watched = match (&mut self.state.episode, &mut self.state.pending) {
            (Episode::Swing(swing), _) => Some((&mut swing.report, &mut swing.watch)),
            (_, Some(pending)) => Some((&mut pending.report, &mut pending.watch)),
            _ => None,
        };
        let Some((report, watch)) = watched else {
            return false;
        };
        watch.least_x = watch.least_x.min(p.x);
        if !report.was_hit() && p.x > watch.least_x + turnback {
            report.hit = 1;
            self.outgoing.reset();
            self.state.outgoing_seen = 0;
        }
        if report.was_hit() {
            watch.outgoing((*p).into(), net_x);
        }
        // Half a second of the outgoing track tells its flight and drag (a fifth left the
        // judged landings 4-8 cm from the truth, half 6 mm);
        // beyond it a flood of outliers would only cost the tick filter restarts.
        if report.was_hit() && self.state.outgoing_seen < OUTGOING_OBSERVATIONS {
            self.state.outgoing_seen += 1;
            let _ = self.outgoing.observe(&Observation::new(t, *p));
        }
        if report.was_hit() && report.seen_landing().is_none() && p.z < landing_height {
            report.has_landing = 1;
            report.landing = (*p).into();
        }
        false
    }

    /// The crossing of the ball the filter tracks, if it heads for the plane.
    fn predicted_crossing(&mut self) -> Option<Crossing> {
        let estimate = self.filter.estimate()?;
        self.predictor
            .hitting_mean(&estimate, self.config.hitting.plane_x)
    }

    fn track_and_maybe_commit(&mut self, now: f64, state: &JointState) {
        let Some(estimate) = self.filter.estimate() else {
            self.state.episode = Episode::Idle;
            return;
        };
        let lead = match self.state.episode {
            Episode::Tracking { lead } => lead,
            // A new ball: its T.
            _ => {
                let [lo, hi] = self.config.hitting.horizon;
                if hi > lo {
                    self.state.rng.random_range(lo..=hi)
                } else {
                    lo
                }
            }
        };
        let was_tracking = matches!(self.state.episode, Episode::Tracking { .. });
        self.state.episode = Episode::Tracking { lead };
        let last_seen = estimate.t;
        if now - last_seen > self.config.control.tracker_timeout {
            // A ball that was coming and went unseen: its report says so.
            let plane_x = self.config.hitting.plane_x;
            if was_tracking && let Some(crossing) = self.predictor.hitting_mean(&estimate, plane_x)
            {
                self.report_let_go(EpisodeReason::TrackerLost, now, &crossing);
            }
            self.lose_track(now);
            return;
        }
        // The crossing alone, no covariance: this runs every tracking tick.
        let Some(crossing) = self
            .predictor
            .hitting_mean(&estimate, self.config.hitting.plane_x)
        else {
            // On or past the plane already.
            self.lose_track(now);
            return;
        };
        let to_go = crossing.time - now;
        let (hitting, predictor) = (&self.config.hitting, &self.predictor);
        // The crossing's σ in the plane (with its covariance), for a timing or a reach test
        // that asks: propagated once a tick at most.
        let sigma = OnceCell::new();
        let plane_sigma =
            || *sigma.get_or_init(|| predictor.hitting_sigma(&estimate, hitting.plane_x));
        if !hitting
            .timing
            .commit_now(hitting.horizon, lead, to_go, plane_sigma)
        {
            return;
        }
        let within_reach = self.within_reach(&crossing, plane_sigma);
        match within_reach {
            Some(aim) if to_go >= self.config.episode.late_share * lead => {
                self.commit(now, state, &aim)
            }
            _ => self.let_go(EpisodeReason::OutOfReach, now, &crossing),
        }
    }

    /// The crossing to commit to: `crossing` itself inside the area; the area's nearest
    /// point if the crossing lies outside by at most `[hitting] area_sigmas` of its σ in
    /// the plane (a prediction still uncertain; the re-aim follows it as it firms); None
    /// beyond.
    fn within_reach(&self, crossing: &Crossing, sigma: impl FnOnce() -> f64) -> Option<Crossing> {
        let nearest = Crossing {
            position: self.nearest_in_area(&crossing.position),
            ..*crossing
        };
        let outside = (crossing.position - nearest.position).norm();
        // The covariance is asked for only when the crossing lies outside the area.
        (outside == 0.0 || outside <= self.config.hitting.area_sigmas * sigma()).then_some(nearest)
    }

    /// The point of the area (`[hitting] area_center` ± `area_size`/2 in y and z) nearest
    /// `p`: `p` itself inside it.
    fn nearest_in_area(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let h = &self.config.hitting;
        let clamp =
            |v: f64, centre: f64, size: f64| v.clamp(centre - 0.5 * size, centre + 0.5 * size);
        Vector3::new(
            p.x,
            clamp(p.y, h.area_center[0], h.area_size[0]),
            clamp(p.z, h.area_center[1], h.area_size[1]),
        )
    }

    /// The commit: the policy's stroke for this crossing, conditioned and time-scaled,
    /// started from where the arm stands; or the ball let go if it cannot be had.
    fn commit(&mut self, now: f64, state: &JointState, crossing: &Crossing) {
        let to_go = crossing.time - now;
        let duration = to_go / self.hit_phase;
        let explore = self.config.hitting.explore;
        let committed = self.committer.commit(
            crossing,
            to_go,
            self.state.target,
            duration,
            explore,
            &mut self.state.rng,
        );
        let Ok(weights) = committed else {
            self.let_go(EpisodeReason::CommitFailed, now, crossing);
            return;
        };
        if !weights.iter().all(|w| w.is_finite()) {
            self.let_go(EpisodeReason::CommitFailed, now, crossing);
            return;
        }
        self.trajectory.set(weights, duration);
        let (mut q0, mut qd0, mut qdd0) = ([0.0; DOF], [0.0; DOF], [0.0; DOF]);
        self.trajectory.setpoint(0.0, &mut q0, &mut qd0, &mut qdd0);
        let offset = std::array::from_fn(|j| state.q[j] - q0[j]);
        // The swing's report replaces a previous one still watching its ball.
        self.finish_pending();
        let mut report = self.report(EpisodeReason::Committed, now, crossing);
        report.committed = 1;
        report.theta.copy_from_slice(&self.committer.theta);
        report.rho.copy_from_slice(&self.committer.rho);
        self.state.counts.commits += 1;
        self.state.episode = Episode::Swing(Swing {
            start: now,
            duration,
            hit_time: now + to_go,
            offset,
            aimed: crossing.position.into(),
            handover: Handover::NONE,
            first_tick: true,
            hit_recorded: false,
            watch: Watch::NOTHING_SEEN,
            report,
        });
        self.state.ignore_until = crossing.time + self.config.episode.hit_window;
    }

    fn reachable(&self, crossing: &Crossing) -> bool {
        self.nearest_in_area(&crossing.position) == crossing.position
    }

    /// Lets this ball go with a report (it was coming), and ignores it until it must be
    /// past the plane — not longer: the next ball may be on its way.
    fn let_go(&mut self, why: EpisodeReason, now: f64, crossing: &Crossing) {
        self.report_let_go(why, now, crossing);
        self.state.ignore_until = crossing.time + self.config.episode.let_go_pause;
        self.filter.reset();
        self.state.episode = Episode::Idle;
    }

    /// A track lost or a ball that never heads for the plane: no episode, a moment's
    /// pause, not longer (the next ball may be in the air already).
    fn lose_track(&mut self, now: f64) {
        self.state.ignore_until = now + self.config.episode.lost_pause;
        self.filter.reset();
        self.state.episode = Episode::Idle;
    }

    /// The report of a ball let go: its context is the state the policy would have seen
    /// now — the crossing, the time left to it, the target — not the last commit's.
    fn report_let_go(&mut self, why: EpisodeReason, now: f64, crossing: &Crossing) {
        let mut report = self.report(why, now, crossing);
        report.context = context(crossing, crossing.time - now, self.state.target);
        self.finish(report, &Watch::NOTHING_SEEN);
    }

    fn report(&self, why: EpisodeReason, now: f64, crossing: &Crossing) -> EpisodeReport {
        let mut report = EpisodeReport::empty();
        report.timestamp_ns = to_ns(now);
        report.reason = why as u32;
        report.policy_version = self.state.policy_version;
        report.predicted_time_ns = to_ns(crossing.time);
        report.predicted_position = crossing.position.into();
        report.context = self.committer.context;
        debug_assert_eq!(report.context.len(), CONTEXT_DIM);
        report
    }

    /// At the hitting time: the racket head (forward kinematics of the measured joints)
    /// and the filter's ball, predicted to that instant. The filter then lets this ball
    /// go: what it does next is the hit.
    fn record_hit(&mut self, state: &JointState, hit_time: f64) {
        let head = self.arm.pose(&state.q, &self.head).translation.vector;
        let racket = self.mount * Point3::from(head);
        let ball = self
            .filter
            .estimate_at(hit_time)
            .map_or([f64::NAN; 3], |e| [e.x[0], e.x[1], e.x[2]]);
        if let Episode::Swing(swing) = &mut self.state.episode {
            swing.hit_recorded = true;
            swing.report.racket_at_hit = racket.coords.into();
            swing.report.ball_at_hit = ball;
        }
        self.learn_drag();
        self.filter.reset();
    }

    /// A ball tracked to the hit tells its drag: both filters start the next ball from
    /// what the last balls told (`[estimator] learn_drag`).
    fn learn_drag(&mut self) {
        if self.config.estimator.learn_drag
            && let Some(ended) = self.filter.estimate()
            && self.drag_prior.learn(&ended)
        {
            let prior = self.drag_prior.prior();
            self.filter.set_drag_prior(prior);
            self.outgoing.set_drag_prior(prior);
        }
    }

    fn finish_pending(&mut self) {
        if let Some(pending) = self.state.pending.take() {
            self.finish(pending.report, &pending.watch);
        }
    }

    /// Judges a hit ball's return from what `watch` saw of it and its outgoing track,
    /// costs the report and queues it.
    fn finish(&mut self, mut report: EpisodeReport, watch: &Watch) {
        if report.was_hit()
            && let Some(estimate) = self.outgoing.estimate()
        {
            report::judge(
                &mut report,
                &estimate,
                watch.at_net,
                &self.config.court,
                &self.predictor.model,
                self.config.episode.ball_radius,
            );
            self.state.counts.returned += u64::from(report.returned);
        }
        report.cost = report::cost(&report, self.config.hitting.target[2]);
        self.state.counts.episodes += 1;
        report.sequence = self.state.counts.episodes;
        self.finished.push(report);
    }
}
