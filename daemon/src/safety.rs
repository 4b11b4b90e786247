//! The last word on every setpoint: inside the joint ranges (with a margin), within the
//! joints' velocity and acceleration limits from one tick to the next, finite or refused.
//!
//! The step from the last setpoint is the velocity, and its change from the last step
//! the acceleration; both are clamped, and the commanded q̇ and q̈ alike. A setpoint that
//! jumps is followed as fast as the limits allow and braked so as to arrive without
//! overshoot, to within one tick's change of step (the plan's own motion plus a
//! correction no faster than what can stop at zero lag). Inside the limits it changes
//! nothing.

use rally_core::robot::Arm;

const DOF: usize = 7;

/// A setpoint with a NaN or an infinity.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct NonFinite;

pub struct Safety {
    lower: [f64; DOF],
    upper: [f64; DOF],
    velocity: [f64; DOF],
    acceleration: [f64; DOF],
    period: f64,
    last: Option<Last>,
}

/// The last setpoint sent, its step from the one before, its commanded q̇, and the
/// planned setpoint it was filtered from.
#[derive(Clone, Copy)]
struct Last {
    q: [f64; DOF],
    step: [f64; DOF],
    qd: [f64; DOF],
    planned: [f64; DOF],
}

impl Safety {
    pub fn new(arm: &Arm, margin: f64, acceleration: &[f64; DOF], period: f64) -> Self {
        let joint = |j: usize| &arm.joints[j.min(arm.dof() - 1)];
        Self {
            lower: std::array::from_fn(|j| joint(j).lower + margin),
            upper: std::array::from_fn(|j| joint(j).upper - margin),
            velocity: std::array::from_fn(|j| joint(j).velocity),
            acceleration: *acceleration,
            period,
            last: None,
        }
    }

    /// Forgets the last setpoint (after a hold): the next starts from `q`, at rest.
    pub fn reset(&mut self, q: &[f64; DOF]) {
        self.last = Some(Last {
            q: *q,
            step: [0.0; DOF],
            qd: [0.0; DOF],
            planned: *q,
        });
    }

    /// Clamps (q, q̇, q̈) into the limits; refused when anything is not finite.
    pub fn filter(
        &mut self,
        q: &mut [f64; DOF],
        qd: &mut [f64; DOF],
        qdd: &mut [f64; DOF],
    ) -> Result<(), NonFinite> {
        if q.iter()
            .chain(qd.iter())
            .chain(qdd.iter())
            .any(|v| !v.is_finite())
        {
            return Err(NonFinite);
        }
        let dt = self.period;
        let (mut step, mut planned) = ([0.0; DOF], [0.0; DOF]);
        for j in 0..DOF {
            let (v, a) = (self.velocity[j], self.acceleration[j]);
            qdd[j] = qdd[j].clamp(-a, a);
            qd[j] = qd[j].clamp(-v, v);
            let target = q[j].clamp(self.lower[j], self.upper[j]);
            planned[j] = target;
            q[j] = match self.last {
                Some(last) => {
                    qd[j] = qd[j].clamp(last.qd[j] - a * dt, last.qd[j] + a * dt);
                    let change = a * dt * dt;
                    let wanted = target - last.q[j];
                    // How far the setpoints lag the plan, and the step that closes it and
                    // can still stop at zero: the plan's step plus at most `braking`.
                    let lag = last.planned[j] - last.q[j];
                    let closing = lag.abs().min(braking(lag.abs(), change)).copysign(lag);
                    let intended = if closing == lag {
                        wanted
                    } else {
                        target - last.planned[j] + closing
                    };
                    let limited = intended
                        .clamp(last.step[j] - change, last.step[j] + change)
                        .clamp(-v * dt, v * dt);
                    let q = if limited == wanted {
                        target
                    } else {
                        (last.q[j] + limited).clamp(self.lower[j], self.upper[j])
                    };
                    step[j] = q - last.q[j];
                    q
                }
                None => target,
            };
        }
        self.last = Some(Last {
            q: *q,
            step,
            qd: *qd,
            planned,
        });
        Ok(())
    }
}

/// The largest step that can still come to rest within `distance`, decelerating by
/// `change` per step: s with s²/2δ + s/2 = distance.
fn braking(distance: f64, change: f64) -> f64 {
    -0.5 * change + (0.25 * change * change + 2.0 * change * distance).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    const PERIOD: f64 = 0.002;
    const ACCELERATION: f64 = 100.0;

    fn safety() -> Safety {
        let urdf = include_str!("../../config/wam7.urdf");
        let arm = Arm::from_urdf(urdf, "racket_head").unwrap();
        Safety::new(&arm, 0.02, &[ACCELERATION; DOF], PERIOD)
    }

    /// Filters `q(t)`'s setpoints for `ticks` ticks from rest at q(0); returns them.
    fn play(safety: &mut Safety, ticks: usize, q: impl Fn(f64) -> [f64; DOF]) -> Vec<[f64; DOF]> {
        safety.reset(&q(0.0));
        (1..=ticks)
            .map(|k| {
                let mut setpoint = q(k as f64 * PERIOD);
                let (mut qd, mut qdd) = ([0.0; DOF], [0.0; DOF]);
                safety.filter(&mut setpoint, &mut qd, &mut qdd).unwrap();
                setpoint
            })
            .collect()
    }

    #[test]
    fn a_stroke_inside_the_limits_passes_unchanged() {
        // 0.3 rad at 1.5 Hz: peak speed 2.8 rad/s, peak acceleration 27 rad/s².
        let stroke = |t: f64| {
            let s = 0.3 * (1.0 - (std::f64::consts::TAU * 1.5 * t).cos());
            std::array::from_fn(|j| 0.5 - 0.1 * j as f64 + s)
        };
        let played = play(&mut safety(), 500, stroke);
        for (k, setpoint) in played.iter().enumerate() {
            let planned = stroke((k + 1) as f64 * PERIOD);
            assert_eq!(*setpoint, planned, "tick {}", k + 1);
        }
    }

    #[test]
    fn a_jump_is_played_within_the_acceleration_and_velocity_limits() {
        let mut safety = safety();
        let played = play(&mut safety, 600, |t| {
            if t > 0.0 { [0.5; DOF] } else { [0.0; DOF] }
        });
        let (mut last, mut last_step) = ([0.0; DOF], [0.0; DOF]);
        for setpoint in &played {
            for (j, (q, last_step)) in setpoint.iter().zip(&mut last_step).enumerate() {
                let step = q - last[j];
                assert!((step - *last_step).abs() <= ACCELERATION * PERIOD * PERIOD + 1e-12);
                assert!(step.abs() <= safety.velocity[j] * PERIOD + 1e-12);
                *last_step = step;
            }
            last = *setpoint;
        }
        // It gets there without overshoot (beyond one tick's change of step, a·dt² = 0.4
        // mrad): 0.5 rad at 100 rad/s² takes 2·√(0.5/100) = 0.14 s accelerating then
        // braking, a few ticks more in discrete steps.
        let top = played.iter().flatten().fold(0.0f64, |m, q| m.max(*q));
        assert!(
            top <= 0.5 + ACCELERATION * PERIOD * PERIOD,
            "overshoot to {top}"
        );
        let arrived = played.iter().position(|q| *q == [0.5; DOF]);
        assert!(
            arrived.is_some_and(|k| (70..=85).contains(&k)),
            "arrived at tick {arrived:?}"
        );
        assert!(
            played[arrived.unwrap_or(0)..]
                .iter()
                .all(|q| *q == [0.5; DOF])
        );
    }

    #[test]
    fn commanded_velocities_change_by_at_most_the_acceleration_limit() {
        let mut safety = safety();
        safety.reset(&[0.0; DOF]);
        let (mut q, mut qd, mut qdd) = ([0.0; DOF], [4.0; DOF], [1e4; DOF]);
        safety.filter(&mut q, &mut qd, &mut qdd).unwrap();
        assert!(
            qd.iter().all(|v| (v - ACCELERATION * PERIOD).abs() < 1e-12),
            "{qd:?}"
        );
        assert!(qdd.iter().all(|a| *a == ACCELERATION));
        let mut nan = [f64::NAN; DOF];
        assert_eq!(safety.filter(&mut nan, &mut qd, &mut qdd), Err(NonFinite));
    }
}
