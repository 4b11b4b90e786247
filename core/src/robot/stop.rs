//! How hard each joint brakes in a controlled stop. Every joint slows at the same rate
//! relative to its speed — joint j at c·|q̇_j| — so the arm stops along the line it was
//! moving on (a stop on path: the racket does not swerve), and c is the largest rate
//! whose torques stay within a share of each joint's effort limit: the inertial
//! torque M(q)(−c·q̇) plus the Coriolis and centrifugal C(q, q̇)q̇ it already needs
//! (gravity is the joint controller's, compensated apart). Each joint's deceleration is
//! then capped by its acceleration limit. A stop the motors cannot follow would leave
//! the arm behind its setpoints and the joint controller swinging it back.

use nalgebra::Vector3;

use super::motion::BrakeLimits;
use super::{Arm, DOF, DynamicsScratch};

/// The slowest deceleration a moving joint is given, rad/s²: a joint barely moving
/// still stops within a few periods.
const FLOOR: f64 = 5.0;

/// What a stop may ask of the arm, and the arm's model to ask it of.
#[derive(Clone, Debug)]
pub struct StopPlanner {
    /// The arm's model (its inertias and effort limits); none: the caps alone.
    arm: Option<Arm>,
    scratch: Option<DynamicsScratch>,
    /// The share of each joint's effort limit the stop's torques may use.
    torque_share: f64,
    /// Each joint's acceleration and jerk limits.
    caps: [BrakeLimits; DOF],
}

impl StopPlanner {
    /// A planner for `arm` (its dynamics bound the decelerations) within `caps`.
    pub fn new(arm: Option<&Arm>, torque_share: f64, caps: [BrakeLimits; DOF]) -> Self {
        Self {
            scratch: arm.map(DynamicsScratch::new),
            arm: arm.cloned(),
            torque_share,
            caps,
        }
    }

    /// The brake limits of a stop from (q, q̇) with the joints' accelerations `qdd`
    /// now: no allocation.
    pub fn limits(
        &mut self,
        q: &[f64; DOF],
        qd: &[f64; DOF],
        qdd: &[f64; DOF],
    ) -> [BrakeLimits; DOF] {
        let rate = match (&self.arm, &mut self.scratch) {
            (Some(arm), Some(scratch)) => path_rate(arm, q, qd, self.torque_share, scratch),
            _ => f64::INFINITY,
        };
        std::array::from_fn(|j| {
            let cap = self.caps[j];
            let on_path = (rate * qd[j].abs()).max(FLOOR);
            BrakeLimits {
                // Never below the acceleration the joint has now: it ramps down from it.
                acceleration: on_path.min(cap.acceleration).max(qdd[j].abs()),
                jerk: cap.jerk,
            }
        })
    }
}

/// The largest c ≥ 0 with |C(q, q̇)q̇ − c·M(q)q̇| ≤ share·effort at every joint (∞
/// when no joint moves).
fn path_rate(
    arm: &Arm,
    q: &[f64; DOF],
    qd: &[f64; DOF],
    share: f64,
    scratch: &mut DynamicsScratch,
) -> f64 {
    let none = Vector3::zeros();
    let (mut coriolis, mut inertial) = ([0.0; DOF], [0.0; DOF]);
    arm.inverse_dynamics(q, qd, &[0.0; DOF], &none, scratch, &mut coriolis);
    arm.inverse_dynamics(q, &[0.0; DOF], qd, &none, scratch, &mut inertial);
    let mut rate = f64::INFINITY;
    for j in 0..DOF {
        let (k, m) = (coriolis[j], inertial[j]);
        let budget = share * arm.joints[j].effort;
        if m.abs() < 1e-12 {
            continue;
        }
        // τ_j(c) = k − c·m must stay within ±budget: c ≤ (k + budget·sign m)/m.
        let bound = (k + budget * m.signum()) / m;
        rate = rate.min(bound.max(0.0));
    }
    rate
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arm() -> Arm {
        let urdf = include_str!("../../../config/wam7.urdf");
        Arm::from_urdf(urdf, super::super::RACKET_HEAD).unwrap()
    }

    const CAPS: [BrakeLimits; DOF] = [BrakeLimits {
        acceleration: 100.0,
        jerk: 8000.0,
    }; DOF];

    /// The decelerations it gives keep every joint's inertial and Coriolis torque
    /// within the share of its effort limit, one joint at it; and they are in the
    /// ratio of the joints' speeds (a stop along the path).
    #[test]
    fn the_stop_uses_the_torque_it_may_and_no_more_along_the_path() {
        let arm = arm();
        let mut planner = StopPlanner::new(Some(&arm), 0.8, CAPS);
        let q = super::super::REST;
        let qd = [1.5, -1.0, 0.5, 2.0, 0.0, 1.0, -0.5];
        let limits = planner.limits(&q, &qd, &[0.0; DOF]);
        // A joint that stands still is given the floor but has nothing to stop.
        let deceleration: [f64; DOF] = std::array::from_fn(|j| {
            if qd[j] == 0.0 {
                0.0
            } else {
                -qd[j].signum() * limits[j].acceleration
            }
        });
        let mut scratch = DynamicsScratch::new(&arm);
        let mut torque = [0.0; DOF];
        arm.inverse_dynamics(
            &q,
            &qd,
            &deceleration,
            &Vector3::zeros(),
            &mut scratch,
            &mut torque,
        );
        let used: Vec<f64> = (0..DOF)
            .map(|j| torque[j].abs() / arm.joints[j].effort)
            .collect();
        let most = used.iter().copied().fold(0.0, f64::max);
        assert!((most - 0.8).abs() < 1e-6, "{used:?}");
        let moving: Vec<usize> = (0..DOF).filter(|j| qd[*j] != 0.0).collect();
        let ratio = limits[moving[0]].acceleration / qd[moving[0]].abs();
        for &j in &moving {
            let r = limits[j].acceleration / qd[j].abs();
            if limits[j].acceleration > FLOOR {
                assert!(
                    (r - ratio).abs() < 1e-9 * ratio,
                    "joint {j}: {r} against {ratio}"
                );
            }
        }
    }

    #[test]
    fn without_a_model_the_caps_are_the_limits() {
        let mut planner = StopPlanner::new(None, 0.8, CAPS);
        let limits = planner.limits(&[0.0; DOF], &[1.0; DOF], &[0.0; DOF]);
        assert!(limits.iter().all(|l| l.acceleration == 100.0));
    }
}
