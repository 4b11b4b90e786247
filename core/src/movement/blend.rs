//! Starting a stroke where the arm is: the setpoint is the stroke plus the offset from
//! the arm's start to the stroke's, faded out smoothly over the first part of the
//! stroke. rallyd plays strokes this way and the learner checks them the same way.

/// 3s² − 2s³ on [0, 1] (clamped): a smooth start and stop.
pub fn smoothstep(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * (3.0 - 2.0 * s)
}

/// d smoothstep / ds (0 outside [0, 1]).
pub fn dsmoothstep(s: f64) -> f64 {
    if (0.0..=1.0).contains(&s) {
        6.0 * s * (1.0 - s)
    } else {
        0.0
    }
}

/// The offset fades out over the first `fraction` of the stroke.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StartBlend {
    /// The share of the stroke the offset fades over, (0, 1].
    pub fraction: f64,
}

impl StartBlend {
    /// What rallyd plays: the offset gone after 30 % of the stroke, well before the hit.
    pub const RALLYD: Self = Self { fraction: 0.3 };

    /// Adds `offset`·fade(t) to `q` and its first and second rates to `qd` and `qdd`, at
    /// `t` into a stroke of `duration`.
    pub fn apply(
        &self,
        t: f64,
        duration: f64,
        offset: &[f64],
        q: &mut [f64],
        qd: &mut [f64],
        qdd: &mut [f64],
    ) {
        let span = self.fraction * duration;
        let s = t / span;
        let fade = 1.0 - smoothstep(s);
        let rate = -dsmoothstep(s) / span;
        let curvature = if (0.0..=1.0).contains(&s) {
            -(6.0 - 12.0 * s) / (span * span)
        } else {
            0.0
        };
        for (((q, qd), qdd), offset) in q
            .iter_mut()
            .zip(qd.iter_mut())
            .zip(qdd.iter_mut())
            .zip(offset)
        {
            *q += offset * fade;
            *qd += offset * rate;
            *qdd += offset * curvature;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_blend_starts_at_the_offset_ends_at_zero_and_its_rates_are_its_derivatives() {
        let blend = StartBlend::RALLYD;
        let offset = [0.4, -0.2];
        let at = |t: f64| {
            let (mut q, mut qd, mut qdd) = ([0.0; 2], [0.0; 2], [0.0; 2]);
            blend.apply(t, 1.0, &offset, &mut q, &mut qd, &mut qdd);
            (q, qd, qdd)
        };
        assert_eq!(at(0.0).0, offset);
        assert_eq!(at(0.3).0, [0.0, 0.0]);
        assert_eq!(at(0.0).1, [0.0, 0.0]);
        for t in [0.05, 0.1, 0.2, 0.29] {
            let h = 1e-6;
            let fd = (at(t + h).0[0] - at(t - h).0[0]) / (2.0 * h);
            assert!(
                (fd - at(t).1[0]).abs() < 1e-6,
                "t {t}: {fd} vs {}",
                at(t).1[0]
            );
        }
    }
}
