//! What each message of the stack becomes in the view, on one timeline `time`: the
//! backend's clock, which stamps every message (s).
//!
//! Entities (the paths the test and docs/view.md name):
//! - `world/arm/<link>`: the arm from its joint states; `world/command/<link>`: the arm
//!   rallyd commands, ghosted (both at most every [`ARM_EVERY`] s of backend time);
//! - `world/ball/truth` (every sim sample) and `world/ball/path` (its flight so far, a
//!   line, every [`PATH_EVERY`] s), `world/ball/observations` (the tracker's),
//!   `world/ball/estimate` (this view's own EKF on those observations, rallyd's filter
//!   and config);
//! - `world/commit/crossing`, `world/commit/covariance` (2σ on the hitting plane, from
//!   the EKF at the commit instant), `world/commit/predicted_path` (the EKF's flight from
//!   there to the plane), `world/commit/racket` (the racket at the planned ρ) and
//!   `world/commit/spin` (the spin rallyd's filter estimated, an arrow along its axis,
//!   1 mm per rad/s), one each per committed episode, at its commit;
//! - `world/target`, `world/landing/sim`, `world/landing/judged`, `world/court/…`;
//! - `metrics/commit_max_us`, `metrics/jitter_max_us`, `metrics/faults`, and `episodes`
//!   (a line per report).

use crate::rerun;
use std::collections::VecDeque;

use nalgebra::{Matrix2, SymmetricEigen, UnitQuaternion, Vector3};
use rally_core::estimation::{BallEstimator, BallFilter, CrossingPredictor, EstimatorConfig};
use rally_core::tracking::Observation;
use rally_ipc::messages::{
    BallObservation, BallTruth, EpisodeReport, EventKind, JointCommand, JointState, SimEvent,
    Telemetry,
};
use rally_ipc::to_seconds;

use crate::arm::{ArmModel, quaternion};

/// The arm is drawn at most this often, s of backend time: 100 Hz is smooth to the eye
/// and keeps a long recording small (the states come at 500 Hz).
pub const ARM_EVERY: f64 = 0.01;

/// The ball's path so far is drawn this often, s of backend time.
pub const PATH_EVERY: f64 = 0.02;

/// Observations kept for the EKF at a commit, s.
const OBSERVATIONS_KEPT: f64 = 3.0;

const TIMELINE: &str = "time";

/// How many of each thing were logged: printed when the view ends.
#[derive(Debug, Default)]
pub struct Logged {
    pub truth: u64,
    pub observations: u64,
    pub states: u64,
    pub commits: u64,
    pub episodes: u64,
}

pub struct View {
    rec: rerun::RecordingStream,
    arm: ArmModel,
    config: EstimatorConfig,
    filter: BallFilter,
    observations: VecDeque<Observation>,
    /// The current launch and its true path so far, and when that was last drawn.
    path: (u64, Vec<[f32; 3]>, f64),
    last_state: f64,
    last_command: f64,
    target: Option<[f64; 2]>,
    pub logged: Logged,
}

impl View {
    /// A view into `rec` of the arm `arm`; its EKF runs with `config`.
    pub fn new(rec: rerun::RecordingStream, arm: ArmModel, config: EstimatorConfig) -> Self {
        Self {
            rec,
            arm,
            filter: BallFilter::new(&config),
            config,
            observations: VecDeque::new(),
            path: (0, Vec::new(), f64::NEG_INFINITY),
            last_state: f64::NEG_INFINITY,
            last_command: f64::NEG_INFINITY,
            target: None,
            logged: Logged::default(),
        }
    }

    pub fn recording(&self) -> &rerun::RecordingStream {
        &self.rec
    }

    /// The still parts: the arm's and the ghost's shapes.
    pub fn log_shapes(&self) -> anyhow::Result<()> {
        self.arm.log_shapes(
            &self.rec,
            "world/arm",
            rerun::Color::from_rgb(190, 190, 200),
        )?;
        self.arm.log_shapes(
            &self.rec,
            "world/command",
            rerun::Color::from_unmultiplied_rgba(255, 170, 0, 70),
        )
    }

    fn at(&self, ns: u64) -> f64 {
        let t = to_seconds(ns);
        self.rec.set_duration_secs(TIMELINE, t);
        t
    }

    pub fn state(&mut self, s: &JointState) -> anyhow::Result<()> {
        let t = to_seconds(s.timestamp_ns);
        if t - self.last_state < ARM_EVERY {
            return Ok(());
        }
        self.last_state = t;
        self.at(s.timestamp_ns);
        self.arm.log_pose(&self.rec, "world/arm", &s.q)?;
        self.logged.states += 1;
        Ok(())
    }

    pub fn command(&mut self, c: &JointCommand) -> anyhow::Result<()> {
        let t = to_seconds(c.timestamp_ns);
        if t - self.last_command < ARM_EVERY || c.q.iter().any(|v| !v.is_finite()) {
            return Ok(());
        }
        self.last_command = t;
        self.at(c.timestamp_ns);
        self.arm.log_pose(&self.rec, "world/command", &c.q)
    }

    pub fn truth(&mut self, b: &BallTruth) -> anyhow::Result<()> {
        if b.launch_id == 0 {
            return Ok(());
        }
        self.at(b.timestamp_ns);
        self.rec.log(
            "world/ball/truth",
            &dot(point(b.position), 0.02, [255, 255, 255]),
        )?;
        self.logged.truth += 1;
        let t = to_seconds(b.timestamp_ns);
        let (launch, path, drawn) = &mut self.path;
        if *launch != b.launch_id {
            (*launch, *drawn) = (b.launch_id, f64::NEG_INFINITY);
            path.clear();
        }
        path.push(point(b.position));
        if t - *drawn >= PATH_EVERY {
            *drawn = t;
            self.rec.log(
                "world/ball/path",
                &rerun::LineStrips3D::new([path.as_slice()])
                    .with_colors([rerun::Color::from_rgb(200, 200, 200)]),
            )?;
        }
        Ok(())
    }

    pub fn observation(&mut self, o: &BallObservation) -> anyhow::Result<()> {
        let observation = Observation::new(to_seconds(o.timestamp_ns), Vector3::from(o.position));
        if !observation.is_finite() {
            return Ok(());
        }
        let t = self.at(o.timestamp_ns);
        self.rec.log(
            "world/ball/observations",
            &dot(point(o.position), 0.008, [255, 80, 200]),
        )?;
        self.logged.observations += 1;
        while self
            .observations
            .front()
            .is_some_and(|old| old.t < t - OBSERVATIONS_KEPT)
        {
            self.observations.pop_front();
        }
        self.observations.push_back(observation);
        if self.filter.observe(&observation).is_ok()
            && let Some(e) = self.filter.estimate()
        {
            let p = [e.x[0], e.x[1], e.x[2]];
            self.rec
                .log("world/ball/estimate", &dot(point(p), 0.012, [0, 220, 120]))?;
        }
        Ok(())
    }

    pub fn telemetry(&mut self, t: &Telemetry) -> anyhow::Result<()> {
        self.at(t.timestamp_ns);
        if t.commit_max_us.is_finite() {
            self.rec.log(
                "metrics/commit_max_us",
                &rerun::Scalars::single(t.commit_max_us),
            )?;
        }
        if t.jitter_max_us.is_finite() {
            self.rec.log(
                "metrics/jitter_max_us",
                &rerun::Scalars::single(t.jitter_max_us),
            )?;
        }
        self.rec.log(
            "metrics/faults",
            &rerun::Scalars::single(f64::from(t.faults)),
        )?;
        // A learner pushing as it learns shows as a staircase.
        self.rec.log(
            "metrics/policy_version",
            &rerun::Scalars::single(t.policy_version as f64),
        )?;
        if self.target != Some(t.target) && t.target.iter().all(|v| v.is_finite()) {
            self.target = Some(t.target);
            self.rec.log(
                "world/target",
                &dot(
                    [t.target[0] as f32, t.target[1] as f32, 0.0],
                    0.06,
                    [255, 60, 60],
                ),
            )?;
        }
        Ok(())
    }

    pub fn event(&mut self, e: &SimEvent) -> anyhow::Result<()> {
        if e.kind() == Some(EventKind::Landing) {
            self.at(e.timestamp_ns);
            self.rec.log(
                "world/landing/sim",
                &dot(point(e.position), 0.05, [255, 255, 255]),
            )?;
        }
        Ok(())
    }

    pub fn episode(&mut self, r: &EpisodeReport) -> anyhow::Result<()> {
        self.at(r.timestamp_ns);
        self.logged.episodes += 1;
        let reason = r.reason().map_or("unknown", |reason| reason.name());
        let fate = r.fate().map_or("unjudged", |fate| fate.name());
        self.rec.log(
            "episodes",
            &rerun::TextLog::new(format!(
                "episode {}: {reason}, hit {}, {fate}, cost {:.3}, spin {:.0} rad/s",
                r.sequence,
                r.was_hit(),
                r.cost,
                spin_of(r).norm()
            )),
        )?;
        if r.is_returned() || r.judged_landing.iter().all(|v| v.is_finite()) {
            self.rec.log(
                "world/landing/judged",
                &dot(point(r.judged_landing), 0.05, [0, 220, 120]),
            )?;
        }
        if r.is_committed() {
            self.commit(r)?;
        }
        Ok(())
    }

    /// The commit of `r`, drawn at its instant: the crossing rallyd predicted, the EKF's
    /// 2σ ellipse there (this view's filter on the observations up to the instant) and
    /// the racket at the planned ρ.
    fn commit(&mut self, r: &EpisodeReport) -> anyhow::Result<()> {
        let to_go = r.context[rally_core::hitting::TO_GO_INDEX];
        let at = to_seconds(r.predicted_time_ns) - to_go;
        self.rec.set_duration_secs(TIMELINE, at);
        self.logged.commits += 1;
        self.rec.log(
            "world/commit/crossing",
            &dot(point(r.predicted_position), 0.025, [255, 220, 0]),
        )?;
        let plane_x = r.predicted_position[0];
        let mut filter = BallFilter::new(&self.config);
        for o in self.observations.iter().filter(|o| o.t <= at) {
            let _ = filter.observe(o);
        }
        let estimate = filter.estimate();
        let predicted = estimate
            .as_ref()
            .and_then(|e| CrossingPredictor::new(&self.config).hitting(e, plane_x));
        if let (Some(e), Some(p)) = (&estimate, &predicted) {
            let model = self.config.flight_model();
            let steps = ((p.crossing.time - e.t) / PATH_EVERY).ceil().max(1.0) as usize;
            let dt = (p.crossing.time - e.t) / steps as f64;
            let flight: Vec<[f32; 3]> = (0..=steps)
                .map(|i| {
                    let x = model.propagate(&e.x, i as f64 * dt, self.config.prediction.step);
                    [x[0] as f32, x[1] as f32, x[2] as f32]
                })
                .collect();
            self.rec.log(
                "world/commit/predicted_path",
                &rerun::LineStrips3D::new([flight])
                    .with_colors([rerun::Color::from_rgb(255, 220, 0)]),
            )?;
        }
        if let Some(p) = predicted {
            // y and z of the crossing (the covariance is over [t, p, v]).
            let c = &p.covariance;
            let plane = Matrix2::new(c[(2, 2)], c[(2, 3)], c[(3, 2)], c[(3, 3)]);
            let eigen = SymmetricEigen::new(plane);
            let (a, b) = (eigen.eigenvalues[0].max(0.0), eigen.eigenvalues[1].max(0.0));
            let major = eigen.eigenvectors.column(0);
            let roll = major[1].atan2(major[0]);
            let rotation = UnitQuaternion::from_euler_angles(roll, 0.0, 0.0);
            self.rec.log(
                "world/commit/covariance",
                &rerun::Ellipsoids3D::from_centers_and_half_sizes(
                    [point(r.predicted_position)],
                    [[0.002, 2.0 * a.sqrt() as f32, 2.0 * b.sqrt() as f32]],
                )
                .with_quaternions([quaternion(&rotation)])
                .with_colors([rerun::Color::from_unmultiplied_rgba(255, 220, 0, 120)]),
            )?;
        }
        // The spin rallyd's filter estimated, as its axis: 1 mm per rad/s.
        let spin = spin_of(r) * SPIN_ARROW_M_PER_RAD_S;
        self.rec.log(
            "world/commit/spin",
            &rerun::Arrows3D::from_vectors([[spin.x as f32, spin.y as f32, spin.z as f32]])
                .with_origins([point(r.predicted_position)])
                .with_colors([rerun::Color::from_rgb(255, 120, 0)]),
        )?;
        let q_hit: Vec<f64> = r.rho[..rally_core::robot::DOF].to_vec();
        if let Some(racket) = self.arm.racket_in_world(&q_hit) {
            self.rec.log(
                "world/commit/racket",
                &rerun::Boxes3D::from_centers_and_half_sizes(
                    [crate::arm::vec3(&racket.translation.vector)],
                    [[0.14, 0.11, 0.003]],
                )
                .with_quaternions([quaternion(&racket.rotation)])
                .with_colors([rerun::Color::from_unmultiplied_rgba(255, 220, 0, 150)]),
            )?;
        }
        Ok(())
    }
}

/// One ball-sized marker: a point of the given radius (m) and colour.
fn dot(at: [f32; 3], radius: f32, rgb: [u8; 3]) -> rerun::Points3D {
    rerun::Points3D::new([at])
        .with_radii([radius])
        .with_colors([rerun::Color::from_rgb(rgb[0], rgb[1], rgb[2])])
}

fn point(p: [f64; 3]) -> [f32; 3] {
    p.map(|v| v as f32)
}

/// The spin axis's arrow in the view, m per rad/s.
const SPIN_ARROW_M_PER_RAD_S: f64 = 0.001;

/// The ball's spin as rallyd's filter estimated it for `r`'s state, rad/s (zero from the
/// 7-state filter; NaN-free).
fn spin_of(r: &EpisodeReport) -> nalgebra::Vector3<f64> {
    let s = &r.context[rally_core::hitting::SPIN_INDICES];
    nalgebra::Vector3::new(s[0], s[1], s[2]).map(|v| if v.is_finite() { v } else { 0.0 })
}
