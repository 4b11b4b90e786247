//! rallyd's configuration (config/rallyd.toml): every key documented there, unknown keys
//! and out-of-range values refused with the key, the value and what would do. Paths in
//! `[files]` are relative to the config file's folder ([`DEFAULT_FOLDER`] without one).

use std::path::{Path, PathBuf};

use rally_core::check::{self, Checked, Invalid, Validate};
use rally_core::court::Court;
use rally_core::robot::DOF;
use serde::{Deserialize, Serialize};

/// Where the files of the built-in defaults are, relative to the working folder.
pub const DEFAULT_FOLDER: &str = "config";

/// The loop's input buffers, sized at start-up: what `[inputs]` may ask of them.
/// Joint states taken per tick at most (one is usual; more is a backend running ahead).
pub const STATE_CAPACITY: usize = 8;
/// Observations taken per tick at most (120 Hz: one in four ticks).
pub const OBSERVATION_CAPACITY: usize = 64;

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RallydConfig {
    pub control: ControlConfig,
    pub realtime: RealtimeConfig,
    pub hitting: HittingConfig,
    pub episode: EpisodeConfig,
    pub inputs: InputConfig,
    /// The net and the opponent's half a hit ball is judged against.
    pub court: Court,
    /// Which ball filter rallyd runs; its settings are the `[files] estimator` file's.
    pub estimator: EstimatorChoice,
    pub files: FilesConfig,
}

/// Which ball filter tracks the incoming and the outgoing ball (`[estimator]`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorChoice {
    /// `ekf` (7 states, no spin) or `ekf-spin` (the spin filter).
    pub filter: rally_core::estimation::FilterKind,
    /// Each ball's track starts from the drag the last balls' tracks ended with
    /// ([`rally_core::estimation::LearnedDragPrior`]); false: always the estimator
    /// config's `[drag_prior]`.
    pub learn_drag: bool,
}

impl Default for EstimatorChoice {
    fn default() -> Self {
        Self {
            filter: Default::default(),
            learn_drag: true,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlConfig {
    /// The loop period, s.
    pub period: f64,
    /// Joint states older than this (wall clock) are a fault, s.
    pub state_timeout: f64,
    /// The same in lockstep, where the sim's time stops while it is descheduled: only a
    /// sim that stays silent this long is dead, s.
    pub lockstep_state_timeout: f64,
    /// A backend that accepts none of rallyd's commands for this long is a fault, s.
    pub rejection_timeout: f64,
    /// That fault holds the arm at least this long after the last rejection (a backend
    /// that rejects strokes takes holds: the fault would flicker with every retry), s.
    pub rejection_hold: f64,
    /// A fault ends once its cause has been gone this long (and the arm has stopped): a
    /// cause that flickers holds one fault, not one per tick, s.
    pub fault_clear: f64,
    /// No observation for this long before the commit abandons the ball, s.
    pub tracker_timeout: f64,
    /// Time from the end of a swing back to rest (longer when a joint would go faster
    /// than half its limit), s.
    pub retract_time: f64,
    /// The posture to rest and retract to, rad.
    pub rest: Vec<f64>,
    /// Setpoints keep this far inside the joint ranges, rad.
    pub limit_margin: f64,
    /// |q̈| limit of the setpoints per joint, rad/s² (the URDF has none): a backstop above
    /// what strokes use (40–80 rad/s² at their peaks).
    pub acceleration_limits: [f64; DOF],
    /// |d³q/dt³| limit of the setpoints per joint, rad/s³: keeps each tick's q, q̇ and q̈
    /// consistent with the next (Δq̈ ≤ jerk·period), far above a stroke's own.
    pub jerk_limits: [f64; DOF],
    /// A fault's controlled stop brakes along the arm's path with at most this share of
    /// each joint's effort limit (the URDF's), within the limits above: a stop the
    /// motors can follow.
    pub stop_torque_share: f64,
    /// Play each stroke ahead of its plan by the lag the arm follows the setpoints with,
    /// as rallyd measures it on its swings (command path, drives, servo): the racket
    /// then meets the ball on time. False: the lag is measured and reported only.
    pub lead_commands: bool,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimeConfig {
    /// SCHED_FIFO at this priority when allowed (0: stay SCHED_OTHER).
    pub fifo_priority: i32,
    /// Lock all memory (mlockall) when allowed.
    pub lock_memory: bool,
    /// Pin the loop to this CPU (none: anywhere).
    pub cpu: Option<usize>,
    /// Wake this much before each deadline and spin the rest, µs.
    pub spin_us: u64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HittingConfig {
    /// The hitting plane x = plane_x in the world, m.
    pub plane_x: f64,
    /// The arm's shoulder in the world (the URDF root), m.
    pub mount: [f64; 3],
    /// The range of T (the thesis's: the time from the commit to the crossing) the
    /// policy learnt, [min, max], s.
    pub horizon: [f64; 2],
    /// When in that range to commit: T drawn per ball, fixed, or as early as the
    /// prediction's σ in the plane allows (`rally exp timing` compares them).
    pub timing: rally_core::hitting::Timing,
    /// Swing only at predicted crossings inside this area of the plane (y, z centre and
    /// width, height), m.
    pub area_center: [f64; 2],
    pub area_size: [f64; 2],
    /// A crossing predicted outside the area by at most this many of its σ in the plane
    /// is swung at, aimed at the area's nearest point: early in a flight the prediction
    /// is uncertain, and the re-aim follows it as it firms. 0: only crossings inside.
    pub area_sigmas: f64,
    /// Observations below this height, m, start or feed no track (a ball on the floor).
    pub track_above: f64,
    /// Whether and how long a stroke under way follows the ball's prediction.
    pub reaim: Reaim,
    /// Sample θ from the policy (learning) or take its mean (evaluation).
    pub explore: bool,
    /// τ_des, where the ball should land, m: in the policy's state (x, y) and the cost.
    /// The start-up value; `rally target` moves it while rallyd runs.
    pub target: [f64; 3],
    pub seed: u64,
}

/// Aiming a stroke under way anew: rallyd commits T ahead, when a spinning ball's
/// predicted crossing can still be centimetres off; as the tracker sees more of the
/// flight, the stroke follows the prediction (the policy's θ for the new state, with the
/// commit's exploration), handed over smoothly from the setpoint the arm was last told.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Reaim {
    /// Whether a stroke under way follows the prediction at all.
    pub enabled: bool,
    /// The stroke follows the prediction until this long before the hit, s (the arm
    /// needs the rest to get there).
    pub until: f64,
    /// A new aim once the predicted crossing has moved this far from the one aimed at
    /// (its shift in time counted at the ball's speed), m.
    pub moved: f64,
}

/// The thresholds of the episode state machine.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EpisodeConfig {
    /// A ball tracked with less than this share of its T left is let go (too late to
    /// swing in time).
    pub late_share: f64,
    /// After a swing's predicted crossing, observations belong to the hit ball (hit and
    /// landing) for this long, s.
    pub hit_window: f64,
    /// A ball seen moving back towards the launcher by this much after the hitting time
    /// was hit, m.
    pub turnback: f64,
    /// The first observation of a hit ball below this height is its landing, m.
    pub landing_height: f64,
    /// After letting a ball go, its observations are ignored until this long past its
    /// predicted crossing, s.
    pub let_go_pause: f64,
    /// After a lost track, observations are ignored this long, s.
    pub lost_pause: f64,
    /// Recovering from a fault this close to rest (every joint), rallyd goes idle at once
    /// instead of retracting, rad.
    pub rest_tolerance: f64,
    /// The ball's radius, m: a judged flight lands with its centre this high and clears
    /// the net by its underside.
    pub ball_radius: f64,
}

/// What rallyd takes in, and what it drops (counted by reason in telemetry).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InputConfig {
    /// A joint state or observation stamped further ahead than the clocks allow by more
    /// than this is dropped, s.
    pub future_tolerance: f64,
    /// Joint angles further than this outside their URDF range are dropped, rad.
    pub joint_tolerance: f64,
    /// Joint speeds beyond this multiple of their URDF limit are dropped.
    pub speed_tolerance: f64,
    /// Observations outside this box of the world are dropped, [[x, y, z] min, max], m.
    pub room: [[f64; 3]; 2],
    /// At most this many observations reach the filter per tick (the newest); more is a
    /// flood and the rest are dropped.
    pub observations_per_tick: usize,
}

/// The files rallyd reads, relative to the config file's folder.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FilesConfig {
    pub urdf: PathBuf,
    /// The ProMP (from `rally promp fit`).
    pub promp: PathBuf,
    /// The hitting policy (JSON of a GaussianPolicy); none: the zero policy, which hits
    /// with the ProMP's own mean at the hit.
    pub policy: Option<PathBuf>,
    /// The estimator config; none: the built-in rally preset.
    pub estimator: Option<PathBuf>,
}

impl Default for ControlConfig {
    fn default() -> Self {
        Self {
            period: 0.002,
            state_timeout: 0.02,
            lockstep_state_timeout: 0.25,
            rejection_timeout: 0.01,
            rejection_hold: 1.0,
            fault_clear: 0.1,
            tracker_timeout: 0.1,
            retract_time: 1.0,
            rest: rally_core::robot::REST.to_vec(),
            limit_margin: 0.02,
            acceleration_limits: [100.0; DOF],
            jerk_limits: [8000.0; DOF],
            stop_torque_share: 0.5,
            lead_commands: true,
        }
    }
}

impl Default for RealtimeConfig {
    fn default() -> Self {
        Self {
            fifo_priority: 50,
            lock_memory: true,
            cpu: None,
            spin_us: 300,
        }
    }
}

impl Default for HittingConfig {
    fn default() -> Self {
        Self {
            plane_x: 0.6,
            mount: [0.0, 0.0, 1.3],
            horizon: [0.60, 0.70],
            timing: rally_core::hitting::Timing::Confident { sigma: 0.04 },
            area_center: [0.0, 1.1],
            area_size: [1.2, 0.7],
            area_sigmas: 2.0,
            track_above: 0.3,
            reaim: Reaim {
                enabled: true,
                until: 0.15,
                moved: 0.005,
            },
            explore: false,
            target: [5.35, 0.0, 0.0],
            seed: 1,
        }
    }
}

impl Default for EpisodeConfig {
    fn default() -> Self {
        Self {
            late_share: 0.5,
            hit_window: 0.6,
            turnback: 0.05,
            landing_height: 0.05,
            let_go_pause: 0.2,
            lost_pause: 0.1,
            rest_tolerance: 0.02,
            ball_radius: 0.02,
        }
    }
}

impl Default for InputConfig {
    fn default() -> Self {
        Self {
            future_tolerance: 0.02,
            joint_tolerance: 0.1,
            speed_tolerance: 2.0,
            room: [[-30.0, -30.0, -1.0], [30.0, 30.0, 20.0]],
            observations_per_tick: 4,
        }
    }
}

impl Default for FilesConfig {
    fn default() -> Self {
        Self {
            urdf: "wam7.urdf".into(),
            promp: "promp.json".into(),
            policy: None,
            estimator: None,
        }
    }
}

pub use check::LoadError;

impl RallydConfig {
    pub fn from_toml(text: &str) -> Result<Self, check::ConfigError> {
        check::from_toml(text)
    }

    /// Reads, parses and checks `path`; the paths of `[files]` are then relative to the
    /// file's folder.
    pub fn load(path: &Path) -> Result<Self, LoadError> {
        let mut config = check::config_file(path, rally_program::read_text(path), Self::from_toml)?;
        let folder = path.parent().unwrap_or(Path::new(""));
        config.files.resolve(folder);
        Ok(config)
    }
}

impl FilesConfig {
    /// Makes every relative path relative to `folder` instead of the working folder.
    pub fn resolve(&mut self, folder: &Path) {
        let resolve = |path: &mut PathBuf| check::relative_to(folder, path);
        resolve(&mut self.urdf);
        resolve(&mut self.promp);
        if let Some(policy) = self.policy.as_mut() {
            resolve(policy);
        }
        if let Some(estimator) = self.estimator.as_mut() {
            resolve(estimator);
        }
    }
}

impl Validate for RallydConfig {
    fn validate(&self) -> Checked {
        self.control.validate().map_err(|e| e.within("control"))?;
        self.realtime.validate().map_err(|e| e.within("realtime"))?;
        self.hitting.validate().map_err(|e| e.within("hitting"))?;
        self.episode.validate().map_err(|e| e.within("episode"))?;
        self.inputs.validate().map_err(|e| e.within("inputs"))?;
        self.court.validate().map_err(|e| e.within("court"))?;
        // Spinning longer than a period would spin through the next deadline.
        let period_us = self.control.period * 1e6;
        if self.realtime.spin_us as f64 >= period_us {
            return Err(Invalid::new(
                "realtime.spin_us",
                self.realtime.spin_us,
                format!("must be less than control.period ({period_us} µs)"),
            ));
        }
        // A state older than a period is stale at once; a timeout shorter than two would
        // fault on every late tick.
        if self.control.state_timeout < 2.0 * self.control.period {
            return Err(Invalid::new(
                "control.state_timeout",
                self.control.state_timeout,
                format!(
                    "must be at least two periods ({} s)",
                    2.0 * self.control.period
                ),
            ));
        }
        Ok(())
    }
}

impl Validate for ControlConfig {
    fn validate(&self) -> Checked {
        check::within("period", self.period, 0.0005..=0.1, "s")?;
        check::within("state_timeout", self.state_timeout, 0.001..=10.0, "s")?;
        check::within(
            "lockstep_state_timeout",
            self.lockstep_state_timeout,
            0.001..=60.0,
            "s",
        )?;
        check::within(
            "rejection_timeout",
            self.rejection_timeout,
            0.001..=10.0,
            "s",
        )?;
        check::within("rejection_hold", self.rejection_hold, 0.0..=60.0, "s")?;
        check::within("fault_clear", self.fault_clear, 0.0..=60.0, "s")?;
        check::within("tracker_timeout", self.tracker_timeout, 0.001..=10.0, "s")?;
        check::within("retract_time", self.retract_time, 0.05..=60.0, "s")?;
        check::count("rest", self.rest.len(), DOF, "angles")?;
        check::all_within("rest", &self.rest, -10.0..=10.0, "rad")?;
        check::within("limit_margin", self.limit_margin, 0.0..=0.5, "rad")?;
        check::all_within(
            "acceleration_limits",
            &self.acceleration_limits,
            1.0..=10_000.0,
            "rad/s²",
        )?;
        check::all_within("jerk_limits", &self.jerk_limits, 100.0..=1e7, "rad/s³")?;
        check::within("stop_torque_share", self.stop_torque_share, 0.05..=1.0, "")
    }
}

impl Validate for RealtimeConfig {
    fn validate(&self) -> Checked {
        if self.fifo_priority != 0 && !(1..=99).contains(&self.fifo_priority) {
            return Err(Invalid::new(
                "fifo_priority",
                self.fifo_priority,
                "must be 0 or 1..=99",
            ));
        }
        if self.spin_us > 100_000 {
            return Err(Invalid::new(
                "spin_us",
                self.spin_us,
                "must be at most 100000 µs",
            ));
        }
        if self
            .cpu
            .is_some_and(|cpu| cpu >= libc::CPU_SETSIZE as usize)
        {
            return Err(Invalid::new(
                "cpu",
                self.cpu.unwrap_or(0),
                format!("must be below {}", libc::CPU_SETSIZE),
            ));
        }
        Ok(())
    }
}

impl Validate for HittingConfig {
    fn validate(&self) -> Checked {
        check::within("plane_x", self.plane_x, -10.0..=10.0, "m")?;
        check::all_within("mount", &self.mount, -10.0..=10.0, "m")?;
        check::ordered("horizon", self.horizon, 0.05..=5.0, "s")?;
        self.timing.validate("timing", self.horizon)?;
        check::all_within("area_center", &self.area_center, -10.0..=10.0, "m")?;
        check::positive("area_size[0]", self.area_size[0], 10.0, "m")?;
        check::positive("area_size[1]", self.area_size[1], 10.0, "m")?;
        check::within("area_sigmas", self.area_sigmas, 0.0..=10.0, "σ")?;
        check::within("track_above", self.track_above, -1.0..=10.0, "m")?;
        check::within(
            "reaim.until",
            self.reaim.until,
            0.0..=self.horizon[1],
            "s (within T)",
        )?;
        check::positive("reaim.moved", self.reaim.moved, 1.0, "m")?;
        let max = rally_core::hitting::MAX_TARGET;
        check::all_within("target", &self.target, -max..=max, "m")
    }
}

impl Validate for EpisodeConfig {
    fn validate(&self) -> Checked {
        check::within("late_share", self.late_share, 0.0..=1.0, "")?;
        check::within("hit_window", self.hit_window, 0.0..=10.0, "s")?;
        check::within("turnback", self.turnback, 0.0..=1.0, "m")?;
        check::within("landing_height", self.landing_height, 0.0..=1.0, "m")?;
        check::within("ball_radius", self.ball_radius, 0.0..=0.2, "m")?;
        check::within("let_go_pause", self.let_go_pause, 0.0..=10.0, "s")?;
        check::within("lost_pause", self.lost_pause, 0.0..=10.0, "s")?;
        check::within("rest_tolerance", self.rest_tolerance, 0.0..=0.5, "rad")
    }
}

impl Validate for InputConfig {
    fn validate(&self) -> Checked {
        check::within("future_tolerance", self.future_tolerance, 0.0..=10.0, "s")?;
        check::within("joint_tolerance", self.joint_tolerance, 0.0..=1.0, "rad")?;
        check::within("speed_tolerance", self.speed_tolerance, 1.0..=10.0, "")?;
        for axis in 0..3 {
            check::ordered(
                &format!("room[·][{axis}]"),
                [self.room[0][axis], self.room[1][axis]],
                -1000.0..=1000.0,
                "m",
            )?;
        }
        if !(1..=OBSERVATION_CAPACITY).contains(&self.observations_per_tick) {
            return Err(Invalid::new(
                "observations_per_tick",
                self.observations_per_tick,
                format!("must be in 1..={}", OBSERVATION_CAPACITY),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_keys_and_values_are_named() {
        let refused = |text: &str, key: &str| {
            let error = RallydConfig::from_toml(text).unwrap_err().to_string();
            assert!(error.contains(key), "{text:?}: {error}");
        };
        refused("[control]\nperiodd = 0.002\n", "periodd");
        refused("[hitting]\nhorizon = [-1.0, 0.5]\n", "hitting.horizon");
        refused("[hitting]\nhorizon = [0.6, inf]\n", "hitting.horizon");
        refused("[hitting]\nhorizon = [0.6, nan]\n", "hitting.horizon");
        refused(
            "[hitting]\nreaim = { enabled = true, until = 0.9, moved = 0.005 }\n",
            "hitting.reaim.until",
        );
        refused(
            "[hitting]\nreaim = { enabled = true, until = 0.1, moved = 0.0 }\n",
            "hitting.reaim.moved",
        );
        refused(
            "[realtime]\nfifo_priority = 120\n",
            "realtime.fifo_priority",
        );
        refused(
            "[hitting]\ntiming = { kind = \"fixed\", horizon = 0.5 }\n",
            "hitting.timing.horizon",
        );
        refused("[control]\nperiod = 1e-12\n", "control.period");
        refused("[control]\nperiod = 3600.0\n", "control.period");
        refused("[hitting]\nplane_x = nan\n", "hitting.plane_x");
        refused(
            "[hitting]\narea_center = [nan, nan]\n",
            "hitting.area_center[0]",
        );
        refused("[hitting]\nmount = [0.0, nan, 0.5]\n", "hitting.mount[1]");
        refused(
            "[realtime]\nspin_us = 9223372036854775807\n",
            "realtime.spin_us",
        );
        refused("[control]\nrest = [0.0, 0.0]\n", "control.rest");
        let confident =
            RallydConfig::from_toml("[hitting]\ntiming = { kind = \"confident\", sigma = 0.04 }\n")
                .unwrap();
        assert_eq!(
            confident.hitting.timing,
            rally_core::hitting::Timing::Confident { sigma: 0.04 }
        );
    }

    #[test]
    fn the_shipped_config_is_the_defaults() {
        let config = RallydConfig::from_toml(include_str!("../../config/rallyd.toml")).unwrap();
        assert_eq!(config, RallydConfig::default());
    }

    #[test]
    fn file_paths_are_relative_to_the_config_files_folder() {
        let folder = tempfile::tempdir().unwrap();
        let path = folder.path().join("rallyd.toml");
        std::fs::write(
            &path,
            "[files]\nurdf = \"robot/wam.urdf\"\npolicy = \"/abs/policy.json\"\n",
        )
        .unwrap();
        let config = RallydConfig::load(&path).unwrap();
        assert_eq!(config.files.urdf, folder.path().join("robot/wam.urdf"));
        assert_eq!(config.files.promp, folder.path().join("promp.json"));
        assert_eq!(
            config.files.policy.as_deref(),
            Some(Path::new("/abs/policy.json"))
        );
    }
}
