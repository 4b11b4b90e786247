//! A world unlike the model (a world file's `[world]`): how the simulated world departs
//! from what the learner, the prior and rallyd believe — the contact, the racket as
//! mounted, the air, the motors, the command path's delay, the cameras' calibration and
//! latency. Only the simulated world plays it (rally-sim, and the sim tracker for its
//! cameras); nothing that plans or learns reads it. Every key defaults to "as the model
//! says", so an empty file is the nominal world; docs/sim.md says what each does to a
//! return, and config/worlds/lab.toml is a plausible lab with each value's source.

use serde::{Deserialize, Serialize};

use crate::check::{self, Checked, ConfigError, Invalid, Validate};

/// A world file: its `[world]` table.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorldFile {
    /// `[world]`.
    pub world: WorldConfig,
}

/// How the simulated world departs from the model (a world file's `[world]`): every factor
/// 1 and every offset 0 is the model's world.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorldConfig {
    /// × the strings' restitution (the model's e), [0.5, 1.25], the product at most 1.
    pub racket_restitution_factor: f64,
    /// × the strings' friction, [0, 3].
    pub racket_friction_factor: f64,
    /// The racket as mounted: roll, pitch, yaw against the URDF's, about the flange,
    /// each within ±10°.
    pub racket_tilt_deg: [f64; 3],
    /// And its centre, moved in the flange frame, each within ±0.05 m.
    pub racket_offset_m: [f64; 3],
    /// × the ball's drag k, [0.5, 2].
    pub drag_factor: f64,
    /// × the URDF's effort limits, [0.3, 2].
    pub torque_limit_factor: f64,
    /// × the motors' stiffness (`[arm] stiffness`), [0.1, 3]; the damping keeps its ratio
    /// (it scales with the square root).
    pub motor_stiffness_factor: f64,
    /// The arm plays each command this late, ms, [0, 50] (whole control periods).
    pub command_delay_ms: f64,
    /// The cameras' calibration error: observations this far from the truth, m, each
    /// within ±0.05 m.
    pub tracker_offset_m: [f64; 3],
    /// Observations stamped this early against the truth (latency not accounted for),
    /// ms, [0, 30].
    pub tracker_delay_ms: f64,
}

impl Default for WorldConfig {
    /// The nominal world: the model's.
    fn default() -> Self {
        Self {
            racket_restitution_factor: 1.0,
            racket_friction_factor: 1.0,
            racket_tilt_deg: [0.0; 3],
            racket_offset_m: [0.0; 3],
            drag_factor: 1.0,
            torque_limit_factor: 1.0,
            motor_stiffness_factor: 1.0,
            command_delay_ms: 0.0,
            tracker_offset_m: [0.0; 3],
            tracker_delay_ms: 0.0,
        }
    }
}

impl Validate for WorldConfig {
    fn validate(&self) -> Checked {
        let within = check::within;
        within(
            "racket_restitution_factor",
            self.racket_restitution_factor,
            0.5..=1.25,
            "",
        )?;
        within(
            "racket_friction_factor",
            self.racket_friction_factor,
            0.0..=3.0,
            "",
        )?;
        check::all_within("racket_tilt_deg", &self.racket_tilt_deg, -10.0..=10.0, "°")?;
        check::all_within("racket_offset_m", &self.racket_offset_m, -0.05..=0.05, "m")?;
        within("drag_factor", self.drag_factor, 0.5..=2.0, "")?;
        within(
            "torque_limit_factor",
            self.torque_limit_factor,
            0.3..=2.0,
            "",
        )?;
        within(
            "motor_stiffness_factor",
            self.motor_stiffness_factor,
            0.1..=3.0,
            "",
        )?;
        within("command_delay_ms", self.command_delay_ms, 0.0..=50.0, "ms")?;
        check::all_within(
            "tracker_offset_m",
            &self.tracker_offset_m,
            -0.05..=0.05,
            "m",
        )?;
        within("tracker_delay_ms", self.tracker_delay_ms, 0.0..=30.0, "ms")
    }
}

impl Validate for WorldFile {
    fn validate(&self) -> Checked {
        self.world.validate().map_err(|e| e.within("world"))
    }
}

impl WorldFile {
    /// A world file's text, checked; the keys it leaves out are the model's.
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        check::from_toml(text)
    }
}

impl WorldConfig {
    /// The strings' restitution in this world for the model's `restitution`: refused
    /// when the product passes 1 (a ball leaving faster than it came, relative to them).
    pub fn restitution(&self, restitution: f64) -> Result<f64, Invalid> {
        let played = restitution * self.racket_restitution_factor;
        if played > 1.0 {
            return Err(Invalid::new(
                "world.racket_restitution_factor",
                self.racket_restitution_factor,
                format!("makes the strings' restitution {played}: it must stay at most 1"),
            ));
        }
        Ok(played)
    }

    /// The racket as mounted against the URDF's, in the flange frame: its tilt (roll,
    /// pitch, yaw) and its centre's offset.
    pub fn racket_mounting(&self) -> nalgebra::Isometry3<f64> {
        let [roll, pitch, yaw] = self.racket_tilt_deg.map(f64::to_radians);
        let [dx, dy, dz] = self.racket_offset_m;
        nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::new(dx, dy, dz),
            nalgebra::UnitQuaternion::from_euler_angles(roll, pitch, yaw),
        )
    }

    /// The command delay in whole control periods of `period` s.
    pub fn command_delay_periods(&self, period: f64) -> usize {
        (self.command_delay_ms * 1e-3 / period).round() as usize
    }

    /// The damping factor that keeps the motors' damping ratio for the stiffness factor.
    pub fn motor_damping_factor(&self) -> f64 {
        self.motor_stiffness_factor.sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_empty_world_is_the_model_and_keys_out_of_range_are_named() {
        assert_eq!(WorldFile::from_toml("").unwrap(), WorldFile::default());
        for (text, key) in [
            ("[world]\ndrag_factor = 3.0\n", "world.drag_factor"),
            (
                "[world]\nracket_tilt_deg = [0.0, 12.0, 0.0]\n",
                "world.racket_tilt_deg[1]",
            ),
            (
                "[world]\ncommand_delay_ms = nan\n",
                "world.command_delay_ms",
            ),
            ("[world]\nspin = 1.0\n", "spin"),
        ] {
            let refused = WorldFile::from_toml(text).unwrap_err().to_string();
            assert!(refused.contains(key), "{text:?}: {refused}");
        }
        let world = WorldConfig {
            racket_restitution_factor: 1.25,
            ..WorldConfig::default()
        };
        assert!(world.restitution(0.9).is_err());
        assert_eq!(world.restitution(0.8).ok(), Some(1.0));
    }

    /// Every world the repository ships is valid.
    #[test]
    fn the_shipped_worlds_parse() {
        for text in [
            include_str!("../../../config/worlds/nominal.toml"),
            include_str!("../../../config/worlds/lab.toml"),
        ] {
            WorldFile::from_toml(text).expect("a shipped world parses");
        }
    }
}
