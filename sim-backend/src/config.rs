//! The simulation's parameters (config/sim.toml), every one with a default and refused
//! when unknown or out of range.

use rally_core::ball::{BallKind, ThrowDistribution};
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    pub physics: PhysicsConfig,
    pub arm: ArmConfig,
    pub racket: RacketConfig,
    pub ball: BallConfig,
    pub launcher: ThrowDistribution,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhysicsConfig {
    /// One physics step, s.
    pub step: f64,
    /// Solver iterations per step; each also integrates, so they are substeps.
    pub substeps: usize,
    /// The control period: a joint command is held for this long, s.
    pub control_period: f64,
    pub gravity: f64,
}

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
    /// Commands older than this make the arm hold where it is, s.
    pub command_timeout: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RacketConfig {
    /// Normal restitution of ball on strings.
    pub restitution: f64,
    pub friction: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BallConfig {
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
        }
    }
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        Self {
            step: 0.001,
            substeps: 8,
            control_period: 0.002,
            gravity: rally_core::ball::STANDARD_GRAVITY,
        }
    }
}

impl Default for ArmConfig {
    fn default() -> Self {
        Self {
            mount: [0.0, 0.0, 0.5],
            rest: rally_core::robot::REST.to_vec(),
            stiffness: vec![40_000.0; 7],
            damping: vec![400.0; 7],
            command_timeout: 0.05,
        }
    }
}

impl Default for RacketConfig {
    fn default() -> Self {
        Self {
            restitution: 0.8,
            friction: 0.3,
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

impl BallConfig {
    /// The preset, its drag overridden if asked.
    pub fn properties(&self) -> rally_core::ball::BallProperties {
        let preset = rally_core::ball::BallProperties::of(self.kind);
        rally_core::ball::BallProperties {
            drag: self.drag.unwrap_or(preset.drag),
            ..preset
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("the sim config does not parse: {0}")]
    Parse(String),
    #[error("{key} = {value}: {reason}")]
    OutOfRange {
        key: &'static str,
        value: String,
        reason: &'static str,
    },
}

impl SimConfig {
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        let config: Self = toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?;
        config.validate()?;
        Ok(config)
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |key, value: f64, reason| ConfigError::OutOfRange {
            key,
            value: value.to_string(),
            reason,
        };
        let p = &self.physics;
        if !(p.step > 0.0 && p.step <= 0.005) {
            return Err(bad("physics.step", p.step, "must be in (0, 0.005] s"));
        }
        let ratio = p.control_period / p.step;
        if !(ratio >= 1.0 && (ratio - ratio.round()).abs() < 1e-9) {
            return Err(bad(
                "physics.control_period",
                p.control_period,
                "must be a whole number of physics steps",
            ));
        }
        if p.substeps == 0 || p.substeps > 64 {
            return Err(bad(
                "physics.substeps",
                p.substeps as f64,
                "must be in 1..=64",
            ));
        }
        let a = &self.arm;
        for (key, values) in [
            ("arm.rest", &a.rest),
            ("arm.stiffness", &a.stiffness),
            ("arm.damping", &a.damping),
        ] {
            if values.len() != 7 || values.iter().any(|v| !v.is_finite()) {
                return Err(ConfigError::OutOfRange {
                    key,
                    value: format!("{values:?}"),
                    reason: "needs 7 finite values",
                });
            }
        }
        if !(a.command_timeout > 0.0 && a.command_timeout.is_finite()) {
            return Err(bad("arm.command_timeout", a.command_timeout, "must be > 0"));
        }
        let r = &self.racket;
        if !(0.0..=1.0).contains(&r.restitution) {
            return Err(bad(
                "racket.restitution",
                r.restitution,
                "must be in [0, 1]",
            ));
        }
        if !(r.friction >= 0.0 && r.friction.is_finite()) {
            return Err(bad("racket.friction", r.friction, "must be ≥ 0"));
        }
        Ok(())
    }

    /// Physics steps per control period.
    pub fn steps_per_period(&self) -> usize {
        (self.physics.control_period / self.physics.step).round() as usize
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
        let ok = SimConfig::from_toml("[ball]\nkind = \"shuttlecock\"\n").unwrap();
        assert_eq!(
            ok.ball.properties().drag,
            rally_core::ball::BallProperties::SHUTTLECOCK.drag
        );
        assert_eq!(ok.steps_per_period(), 2);
    }
}

#[cfg(test)]
mod shipped {
    /// config/sim.toml parses and says what the defaults are.
    #[test]
    fn the_shipped_config_is_the_defaults() {
        let text = include_str!("../../config/sim.toml");
        let config = super::SimConfig::from_toml(text).expect("config/sim.toml parses");
        assert_eq!(config, super::SimConfig::default());
    }
}
