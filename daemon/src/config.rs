//! rallyd's configuration (config/rallyd.toml): every key documented there, unknown keys
//! and out-of-range values refused with the key named.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RallydConfig {
    pub control: ControlConfig,
    pub realtime: RealtimeConfig,
    pub hitting: HittingConfig,
    pub files: FilesConfig,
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
    /// No observation for this long before the commit abandons the ball, s.
    pub tracker_timeout: f64,
    /// Time from the end of a swing back to rest, s.
    pub retract_time: f64,
    /// The posture to rest and retract to, rad.
    pub rest: Vec<f64>,
    /// Setpoints keep this far inside the joint ranges, rad.
    pub limit_margin: f64,
    /// |q̈| limit of the setpoints per joint, rad/s² (URDF has none): a backstop against
    /// a setpoint that jumps, above what learnt strokes use (40–80 rad/s² at their peaks).
    pub acceleration_limits: [f64; 7],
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
    /// Observations below this height, m, start or feed no track (a ball on the floor).
    pub track_above: f64,
    /// Sample θ from the policy (learning) or take its mean (evaluation).
    pub explore: bool,
    /// τ_des, where the ball should land, m: in the policy's state (x, y) and the cost.
    /// The start-up value; `rally target` moves it while rallyd runs.
    pub target: [f64; 3],
    pub seed: u64,
}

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
            tracker_timeout: 0.1,
            retract_time: 1.0,
            rest: rally_core::movement::REST.to_vec(),
            limit_margin: 0.02,
            acceleration_limits: [100.0; 7],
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
            mount: [0.0, 0.0, 0.5],
            horizon: [0.60, 0.70],
            timing: rally_core::hitting::Timing::Confident { sigma: 0.04 },
            area_center: [0.0, 1.1],
            area_size: [1.2, 0.7],
            track_above: 0.3,
            explore: false,
            target: [5.0, 0.0, 0.0],
            seed: 1,
        }
    }
}

impl Default for FilesConfig {
    fn default() -> Self {
        Self {
            urdf: "config/wam7.urdf".into(),
            promp: "config/promp.json".into(),
            policy: None,
            estimator: None,
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("the rallyd config does not parse: {0}")]
    Parse(String),
    #[error("{key} = {value}: {reason}")]
    OutOfRange {
        key: &'static str,
        value: String,
        reason: &'static str,
    },
    #[error("{key}: {reason}")]
    Invalid { key: &'static str, reason: String },
}

impl RallydConfig {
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
        let positive = |key, value: f64| {
            if value > 0.0 && value.is_finite() {
                Ok(())
            } else {
                Err(bad(key, value, "must be finite and > 0"))
            }
        };
        let c = &self.control;
        positive("control.period", c.period)?;
        positive("control.state_timeout", c.state_timeout)?;
        positive("control.lockstep_state_timeout", c.lockstep_state_timeout)?;
        positive("control.tracker_timeout", c.tracker_timeout)?;
        positive("control.retract_time", c.retract_time)?;
        if c.rest.len() != 7 || c.rest.iter().any(|v| !v.is_finite()) {
            return Err(ConfigError::OutOfRange {
                key: "control.rest",
                value: format!("{:?}", c.rest),
                reason: "needs 7 finite angles",
            });
        }
        if !(0.0..0.5).contains(&c.limit_margin) {
            return Err(bad(
                "control.limit_margin",
                c.limit_margin,
                "must be in [0, 0.5)",
            ));
        }
        if let Some(a) = c
            .acceleration_limits
            .iter()
            .find(|a| !(a.is_finite() && **a > 0.0))
        {
            return Err(bad(
                "control.acceleration_limits",
                *a,
                "every limit must be finite and > 0",
            ));
        }
        if !(1..=99).contains(&self.realtime.fifo_priority) && self.realtime.fifo_priority != 0 {
            return Err(bad(
                "realtime.fifo_priority",
                self.realtime.fifo_priority as f64,
                "must be 0 or 1..=99",
            ));
        }
        let h = &self.hitting;
        positive("hitting.horizon", h.horizon[0])?;
        if h.horizon[1] < h.horizon[0] {
            return Err(bad(
                "hitting.horizon",
                h.horizon[1],
                "the range's max is below its min",
            ));
        }
        positive("hitting.area_size", h.area_size[0].min(h.area_size[1]))?;
        if !rally_core::hitting::valid_target([h.target[0], h.target[1]])
            || !h.target[2].is_finite()
        {
            return Err(ConfigError::OutOfRange {
                key: "hitting.target",
                value: format!("{:?}", h.target),
                reason: "must be finite, x and y within 100 m",
            });
        }
        h.timing
            .validate(h.horizon)
            .map_err(|reason| ConfigError::Invalid {
                key: "hitting.timing",
                reason,
            })?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_keys_and_values_are_named() {
        assert!(
            RallydConfig::from_toml("[control]\nperiodd = 0.002\n")
                .unwrap_err()
                .to_string()
                .contains("periodd")
        );
        let err = RallydConfig::from_toml("[hitting]\nhorizon = [-1.0, 0.5]\n").unwrap_err();
        assert!(err.to_string().contains("hitting.horizon"), "{err}");
        let err = RallydConfig::from_toml("[realtime]\nfifo_priority = 120\n").unwrap_err();
        assert!(err.to_string().contains("realtime.fifo_priority"), "{err}");
        let err =
            RallydConfig::from_toml("[hitting]\ntiming = { kind = \"fixed\", horizon = 0.5 }\n")
                .unwrap_err();
        assert!(err.to_string().contains("hitting.timing"), "{err}");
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
}
