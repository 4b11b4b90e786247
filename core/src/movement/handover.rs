//! Handing a stroke under way over to a new one: when rallyd aims the stroke anew (the
//! ball's predicted crossing moved), the new stroke's setpoint differs from the one the
//! arm was just told. The difference in position and velocity at the hand-over is added
//! to the new stroke and faded out with a cubic Hermite blend, so that the setpoint stays
//! continuous in position and velocity and is the new stroke's own from the fade's end
//! on (the hit).

/// A position and velocity difference faded out over `[start, start + span]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Handover<const N: usize> {
    /// When the fade starts, s.
    pub start: f64,
    /// How long it lasts, s (positive).
    pub span: f64,
    /// The old setpoint less the new one at `start`: position.
    pub position: [f64; N],
    /// … and velocity.
    pub velocity: [f64; N],
}

impl<const N: usize> Handover<N> {
    /// No hand-over: adds nothing.
    pub const NONE: Self = Self {
        start: 0.0,
        span: 1.0,
        position: [0.0; N],
        velocity: [0.0; N],
    };

    /// Adds the faded difference at `t` to `q` and its first and second rates to `qd`
    /// and `qdd`.
    pub fn apply(&self, t: f64, q: &mut [f64; N], qd: &mut [f64; N], qdd: &mut [f64; N]) {
        let s = (t - self.start) / self.span;
        if !(0.0..1.0).contains(&s) {
            return;
        }
        // The cubic Hermite basis for a value (h0: 1 → 0) and a slope (h1: 1 → 0), both
        // with zero value and slope at s = 1.
        let (h0, dh0, ddh0) = (
            1.0 - s * s * (3.0 - 2.0 * s),
            6.0 * s * (s - 1.0),
            12.0 * s - 6.0,
        );
        let (h1, dh1, ddh1) = (
            s * (1.0 - s) * (1.0 - s),
            (1.0 - s) * (1.0 - 3.0 * s),
            6.0 * s - 4.0,
        );
        let span = self.span;
        for j in 0..N {
            let (dq, dv) = (self.position[j], self.velocity[j]);
            q[j] += dq * h0 + dv * span * h1;
            qd[j] += dq * dh0 / span + dv * dh1;
            qdd[j] += dq * ddh0 / (span * span) + dv * ddh1 / span;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(handover: &Handover<2>, t: f64) -> ([f64; 2], [f64; 2], [f64; 2]) {
        let (mut q, mut qd, mut qdd) = ([0.0; 2], [0.0; 2], [0.0; 2]);
        handover.apply(t, &mut q, &mut qd, &mut qdd);
        (q, qd, qdd)
    }

    /// At its start it is the difference itself, position and velocity; at its end and
    /// after it adds nothing; in between its rates are its derivatives.
    #[test]
    fn it_starts_at_the_difference_ends_at_nothing_and_its_rates_are_its_derivatives() {
        let handover = Handover {
            start: 0.2,
            span: 0.3,
            position: [0.05, -0.02],
            velocity: [0.4, 0.1],
        };
        assert_eq!(at(&handover, 0.2).0, handover.position);
        assert_eq!(at(&handover, 0.2).1, handover.velocity);
        for t in [0.5, 0.7] {
            assert_eq!(at(&handover, t), ([0.0; 2], [0.0; 2], [0.0; 2]));
        }
        let near_end = at(&handover, 0.5 - 1e-9);
        assert!(near_end.0.iter().chain(&near_end.1).all(|v| v.abs() < 1e-7));
        assert_eq!(at(&handover, 0.1).0, [0.0; 2], "nothing before it starts");
        let h = 1e-6;
        for t in [0.21, 0.3, 0.4, 0.49] {
            for j in 0..2 {
                let rate = (at(&handover, t + h).0[j] - at(&handover, t - h).0[j]) / (2.0 * h);
                let curvature = (at(&handover, t + h).1[j] - at(&handover, t - h).1[j]) / (2.0 * h);
                assert!((rate - at(&handover, t).1[j]).abs() < 1e-6, "t {t}");
                assert!((curvature - at(&handover, t).2[j]).abs() < 1e-4, "t {t}");
            }
        }
    }
}
