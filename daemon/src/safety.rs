//! The last word on every setpoint: inside the joint ranges (with a margin), within the
//! joints' velocity limits from one tick to the next, finite or refused.

use rally_core::robot::Arm;

const DOF: usize = 7;

/// A setpoint with a NaN or an infinity.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct NonFinite;

pub struct Safety {
    lower: [f64; DOF],
    upper: [f64; DOF],
    velocity: [f64; DOF],
    period: f64,
    last: Option<[f64; DOF]>,
}

impl Safety {
    pub fn new(arm: &Arm, margin: f64, period: f64) -> Self {
        let joint = |j: usize| &arm.joints[j.min(arm.dof() - 1)];
        Self {
            lower: std::array::from_fn(|j| joint(j).lower + margin),
            upper: std::array::from_fn(|j| joint(j).upper - margin),
            velocity: std::array::from_fn(|j| joint(j).velocity),
            period,
            last: None,
        }
    }

    /// Forgets the last setpoint (after a hold): the next starts from `q`.
    pub fn reset(&mut self, q: &[f64; DOF]) {
        self.last = Some(*q);
    }

    /// Clamps (q, q̇) into the limits; refused when anything is not finite.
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
        for j in 0..DOF {
            qd[j] = qd[j].clamp(-self.velocity[j], self.velocity[j]);
            let mut target = q[j].clamp(self.lower[j], self.upper[j]);
            if let Some(last) = self.last {
                let step = self.velocity[j] * self.period;
                target = target.clamp(last[j] - step, last[j] + step);
            }
            q[j] = target;
        }
        self.last = Some(*q);
        Ok(())
    }
}
