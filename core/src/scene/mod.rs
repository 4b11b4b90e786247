//! The scene (config/sim.toml): physics, the arm's mount and motors, the racket, the
//! ball, the launcher's throws and the court — read by the simulator and by the learner,
//! which trains on the same throws with the same ball. Every key has a default; one that
//! is unknown or out of range is refused. And the world the simulator plays, which may
//! differ from the scene the learner believes ([`WorldFile`]).

use crate::ball::{BallKind, ThrowDistribution};
use crate::check::{self, Checked, Invalid, Validate};
use crate::court::Court;
use crate::robot::DOF;
use serde::{Deserialize, Serialize};

pub use crate::check::ConfigError;
pub use world::{WorldConfig, WorldFile};

mod world;

/// The simulated scene (config/sim.toml): the physics, the arm, the racket, the ball, the
/// launcher and the court — what the sim builds and the learner's model believes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// `[physics]`.
    pub physics: PhysicsConfig,
    /// `[arm]`.
    pub arm: ArmConfig,
    /// `[racket]`.
    pub racket: RacketConfig,
    /// `[ball]`.
    pub ball: BallConfig,
    /// `[launcher]`: the throws.
    pub launcher: ThrowDistribution,
    /// `[court]`.
    pub court: Court,
}

/// The physics step and the control period (`[physics]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhysicsConfig {
    /// One physics step, s.
    pub step: f64,
    /// Solver iterations per step; each also integrates, so they are substeps.
    pub substeps: usize,
    /// The control period: a joint command is held for this long, s.
    pub control_period: f64,
    /// Gravity, m/s², pulling along −z.
    pub gravity: f64,
}

/// The arm's mount, rest posture, motors and brakes (`[arm]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmConfig {
    /// The arm's root (the shoulder) in the world, m.
    pub mount: [f64; 3],
    /// The posture the arm starts in and holds without commands, rad.
    pub rest: Vec<f64>,
    /// Joint motor stiffness, 1/s² (acceleration-based: the solver scales it by each
    /// joint's effective inertia), per joint.
    pub stiffness: Vec<f64>,
    /// Joint motor damping, 1/s, per joint.
    pub damping: Vec<f64>,
    /// Commands older than this are stale, and this long without one the arm stops
    /// (brakes, then holds where it stopped), s.
    pub command_timeout: f64,
    /// How hard the arm brakes each joint in a stop (told to hold, or commands
    /// stopped): |q̈| at most, rad/s².
    pub brake_acceleration: [f64; DOF],
    /// |d³q/dt³| at most in a stop, rad/s³.
    pub brake_jerk: [f64; DOF],
    /// The share of each joint's effort limit (the URDF's) a stop may brake with, along the
    /// arm's path, (0, 1].
    pub brake_torque_share: f64,
}

/// The strings (`[racket]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RacketConfig {
    /// Normal restitution of ball on strings.
    pub restitution: f64,
    /// Coulomb friction of ball on strings.
    pub friction: f64,
    /// The share of `friction` the fast model and the prior plan with: rapier's
    /// multibody racket applies a fraction of Coulomb's friction in an impact, one that
    /// varies with the posture and the racket's speed (docs/sim.md). The simulated
    /// world applies `friction` and never reads this.
    pub model_friction_share: f64,
}

/// The ball (`[ball]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BallConfig {
    /// Its kind, and with it its mass, radius and drag.
    pub kind: BallKind,
    /// Overrides the preset's drag k, 1/m (0: a ball in vacuum).
    pub drag: Option<f64>,
    /// Restitution on the floor.
    pub floor_restitution: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            physics: PhysicsConfig::default(),
            arm: ArmConfig::default(),
            racket: RacketConfig::default(),
            ball: BallConfig::default(),
            launcher: ThrowDistribution {
                plane_x: 0.6,
                area_center: [0.0, 1.1],
                ..ThrowDistribution::default()
            },
            court: Court::default(),
        }
    }
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        Self {
            step: 0.001,
            substeps: 8,
            control_period: 0.002,
            gravity: crate::ball::STANDARD_GRAVITY,
        }
    }
}

impl Default for ArmConfig {
    fn default() -> Self {
        Self {
            mount: [0.0, 0.0, 1.3],
            rest: crate::robot::REST.to_vec(),
            stiffness: vec![40_000.0; 7],
            damping: vec![400.0; 7],
            command_timeout: 0.05,
            brake_acceleration: [100.0; DOF],
            brake_jerk: [8000.0; DOF],
            brake_torque_share: 0.5,
        }
    }
}

impl Default for RacketConfig {
    fn default() -> Self {
        Self {
            restitution: 0.8,
            friction: 0.3,
            model_friction_share: STROKE_FRICTION,
        }
    }
}

impl Default for BallConfig {
    fn default() -> Self {
        Self {
            kind: BallKind::TableTennis,
            drag: None,
            floor_restitution: 0.85,
        }
    }
}

impl RacketConfig {
    /// The restitution the fast contact model uses for these strings: rapier's contact
    /// against the motor-driven arm returns [`MULTIBODY_RESTITUTION`] of the material's
    /// normal speed (measured; tests/world.rs in rally-sim checks it), so the learner and
    /// the contact-aware prior use the calibrated value.
    pub fn effective_restitution(&self) -> f64 {
        self.restitution * MULTIBODY_RESTITUTION
    }

    /// The friction the learner and the prior use for the strings, μ ×
    /// `model_friction_share` ([`STROKE_FRICTION`] unless set): what a ball meets on
    /// them in the simulator's strokes, as for their restitution.
    pub fn effective_friction(&self) -> f64 {
        self.friction * self.model_friction_share
    }
}

/// The share of the strings' restitution rapier's multibody racket returns.
pub const MULTIBODY_RESTITUTION: f64 = 0.90;

/// The share of the strings' Coulomb friction rapier's multibody racket applies in an
/// impact on the still racket at the rest posture: its solver bounds the friction
/// impulse by μ times each substep's normal impulse, 0.145–0.15 of the whole at μ
/// 0.1–0.3 (measured; tests/world.rs in rally-sim checks a spinning ball against it).
/// Other postures and a swinging racket give more, not by one factor (docs/sim.md).
pub const MULTIBODY_FRICTION: f64 = 0.15;

/// The share the model plans with unless told otherwise: what rapier applies, on the
/// whole, in the strokes rallyd plays — the share at which returns of topspin balls
/// through the whole stack land with no median offset (0.15 left them 0.31 m short,
/// 0.22 0.15 m short, 0.30 0.02 m long; docs/results/spin.md).
pub const STROKE_FRICTION: f64 = 0.30;

impl BallConfig {
    /// The preset, its drag overridden if asked.
    pub fn properties(&self) -> crate::ball::BallProperties {
        let preset = crate::ball::BallProperties::of(self.kind);
        crate::ball::BallProperties {
            drag: self.drag.unwrap_or(preset.drag),
            ..preset
        }
    }
}

impl SimConfig {
    /// The flight of this scene's ball: its gravity and its Magnus coefficient.
    pub fn flight(&self) -> crate::ball::FlightModel {
        crate::ball::FlightModel::new(self.physics.gravity)
            .with_magnus(self.ball.properties().magnus)
    }

    /// Reads a config: every key not in `text` keeps its default (a section may name only
    /// some of its keys); unknown keys and out-of-range values are refused by name.
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        check::from_toml_over(text, &Self::default())
    }

    /// Physics steps per control period.
    pub fn steps_per_period(&self) -> usize {
        (self.physics.control_period / self.physics.step).round() as usize
    }
}

impl Validate for SimConfig {
    fn validate(&self) -> Checked {
        let p = &self.physics;
        check::positive("physics.step", p.step, 0.005, "s")?;
        check::within(
            "physics.control_period",
            p.control_period,
            0.0005..=0.1,
            "s",
        )?;
        let ratio = p.control_period / p.step;
        if !(ratio >= 1.0 && (ratio - ratio.round()).abs() < 1e-9) {
            return Err(Invalid::new(
                "physics.control_period",
                p.control_period,
                format!("must be a whole number of physics steps ({} s)", p.step),
            ));
        }
        if !(1..=64).contains(&p.substeps) {
            return Err(Invalid::new(
                "physics.substeps",
                p.substeps,
                "must be in 1..=64",
            ));
        }
        check::within("physics.gravity", p.gravity, 0.0..=100.0, "m/s²")?;
        let a = &self.arm;
        check::all_within("arm.mount", &a.mount, -10.0..=10.0, "m")?;
        check::count("arm.rest", a.rest.len(), DOF, "angles")?;
        check::all_within("arm.rest", &a.rest, -10.0..=10.0, "rad")?;
        check::count("arm.stiffness", a.stiffness.len(), DOF, "values")?;
        check::all_within("arm.stiffness", &a.stiffness, 0.0..=1e9, "1/s²")?;
        check::count("arm.damping", a.damping.len(), DOF, "values")?;
        check::all_within("arm.damping", &a.damping, 0.0..=1e7, "1/s")?;
        check::positive("arm.command_timeout", a.command_timeout, 10.0, "s")?;
        check::all_within(
            "arm.brake_acceleration",
            &a.brake_acceleration,
            1.0..=10_000.0,
            "rad/s²",
        )?;
        check::all_within("arm.brake_jerk", &a.brake_jerk, 100.0..=1e7, "rad/s³")?;
        check::within(
            "arm.brake_torque_share",
            a.brake_torque_share,
            0.05..=1.0,
            "",
        )?;
        let r = &self.racket;
        check::within("racket.restitution", r.restitution, 0.0..=1.0, "")?;
        check::within("racket.friction", r.friction, 0.0..=10.0, "")?;
        check::within(
            "racket.model_friction_share",
            r.model_friction_share,
            0.0..=1.0,
            "",
        )?;
        let b = &self.ball;
        if let Some(drag) = b.drag {
            check::within("ball.drag", drag, 0.0..=10.0, "1/m")?;
        }
        check::within("ball.floor_restitution", b.floor_restitution, 0.0..=1.0, "")?;
        self.launcher.validate().map_err(|e| e.within("launcher"))?;
        self.court.validate().map_err(|e| e.within("court"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_keys_and_bad_values_are_named() {
        let err = SimConfig::from_toml("[physics]\nstepp = 0.001\n").unwrap_err();
        assert!(err.to_string().contains("stepp"), "{err}");
        let err = SimConfig::from_toml("[physics]\ncontrol_period = 0.0025\n").unwrap_err();
        assert!(err.to_string().contains("physics.control_period"), "{err}");
        let err = SimConfig::from_toml("[racket]\nrestitution = 1.5\n").unwrap_err();
        assert!(err.to_string().contains("racket.restitution"), "{err}");
        for (text, key) in [
            ("[physics]\ngravity = nan\n", "physics.gravity"),
            (
                "[arm]\nstiffness = [-1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]\n",
                "arm.stiffness[0]",
            ),
            (
                "[ball]\nfloor_restitution = 5.0\n",
                "ball.floor_restitution",
            ),
            (
                "[racket]\nmodel_friction_share = 1.5\n",
                "racket.model_friction_share",
            ),
            ("[ball]\ndrag = -0.1\n", "ball.drag"),
            ("[ball]\ndrag = 1e300\n", "ball.drag"),
            ("[arm]\nmount = [0.0, nan, 0.5]\n", "arm.mount[1]"),
            ("[arm]\ncommand_timeout = 1e300\n", "arm.command_timeout"),
            ("[launcher]\nplane_x = nan\n", "launcher.plane_x"),
            (
                "[launcher]\nflight_time = [0.0, 0.0]\n",
                "launcher.flight_time",
            ),
            ("[launcher]\ndistance = [3.6, 3.0]\n", "launcher.distance"),
        ] {
            let err = SimConfig::from_toml(text).unwrap_err().to_string();
            assert!(err.contains(key), "{text:?}: {err}");
        }
        // A partial [launcher] keeps the other keys' defaults (the sim's, not the core's).
        let partial = SimConfig::from_toml("[launcher]\nflight_time = [0.9, 1.0]\n").unwrap();
        assert_eq!(partial.launcher.flight_time, [0.9, 1.0]);
        assert_eq!(
            partial.launcher.plane_x,
            SimConfig::default().launcher.plane_x
        );
        let ok = SimConfig::from_toml("[ball]\nkind = \"shuttlecock\"\n").unwrap();
        assert_eq!(
            ok.ball.properties().drag,
            crate::ball::BallProperties::SHUTTLECOCK.drag
        );
        assert_eq!(ok.steps_per_period(), 2);
    }
}

#[cfg(test)]
mod shipped {
    use crate::ball::FlightModel;
    use rand::SeedableRng;

    /// The lowest a throw's underside passes over the net's top, m, over `count` throws.
    fn lowest_over_the_net(config: &super::SimConfig, count: usize) -> f64 {
        let flight = FlightModel::new(config.physics.gravity);
        let ball = config.ball.properties();
        let court = &config.court;
        let mut rng = rand::rngs::SmallRng::seed_from_u64(11);
        let mut lowest = f64::INFINITY;
        for _ in 0..count {
            let throw = config.launcher.sample(&flight, ball.drag, &mut rng);
            assert!(
                throw.launch.position.x > court.net_x,
                "launched beyond the net"
            );
            let mut x = throw.launch.to_vector();
            while x[0] > court.net_x {
                x = flight.step(&x, 0.001);
            }
            lowest = lowest.min(x[2] - ball.radius - court.net_height);
        }
        lowest
    }

    /// The launcher stands on the opponent's side and every throw clears the net, for
    /// each ball the repository configures.
    #[test]
    fn the_shipped_throws_clear_the_net() {
        for text in [
            include_str!("../../../config/sim.toml"),
            include_str!("../../../config/shuttlecock/sim.toml"),
        ] {
            let config = super::SimConfig::from_toml(text).expect("parses");
            let lowest = lowest_over_the_net(&config, 500);
            assert!(
                lowest > 0.05,
                "{:?}: {lowest} m over the net",
                config.ball.kind
            );
        }
    }

    /// config/sim.toml parses and says what the defaults are.
    #[test]
    fn the_shipped_config_is_the_defaults() {
        let text = include_str!("../../../config/sim.toml");
        let config = super::SimConfig::from_toml(text).expect("config/sim.toml parses");
        assert_eq!(config, super::SimConfig::default());
    }
}
