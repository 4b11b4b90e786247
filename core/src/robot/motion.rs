//! One joint's commanded motion and the two things done with it everywhere a setpoint is
//! made: stepping it on by one period at a constant jerk, and braking it to rest — the
//! controlled stop (IEC 60204-1's category 1: brake under control, then hold where it
//! stopped). rallyd's safety layer brakes its commands this way on a fault; a backend
//! brakes its arm this way when commands stop or it is told to hold.
//!
//! Written by hand: braking to zero speed is one branch of the jerk-limited
//! time-optimal profile (what Ruckig's velocity interface computes for a whole
//! trajectory); here it is a per-period rule of a few lines that allocates nothing.

/// A joint's position, speed and acceleration (rad, rad/s, rad/s²).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct JointMotion {
    /// Position, rad.
    pub q: f64,
    /// Speed, rad/s.
    pub v: f64,
    /// Acceleration, rad/s².
    pub a: f64,
}

/// How hard a joint may brake: its acceleration and jerk limits (rad/s², rad/s³).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BrakeLimits {
    /// |q̈| at most, rad/s².
    pub acceleration: f64,
    /// |d³q/dt³| at most, rad/s³.
    pub jerk: f64,
}

impl JointMotion {
    /// At rest at `q`.
    pub const fn rest(q: f64) -> Self {
        Self { q, v: 0.0, a: 0.0 }
    }

    /// The motion `dt` on, its acceleration going linearly to `a` (a constant jerk over
    /// the step, as a smooth plan's is to within Δt⁴).
    pub fn stepped(&self, a: f64, dt: f64) -> Self {
        Self {
            q: self.q + self.v * dt + (2.0 * self.a + a) * dt * dt / 6.0,
            v: self.v + 0.5 * (self.a + a) * dt,
            a,
        }
    }

    /// The speed once the acceleration is ramped to zero as fast as `jerk` allows (plus
    /// half a step of it: the ramp ends within a step, not on one).
    pub fn levelled(&self, jerk: f64, dt: f64) -> f64 {
        self.v + self.a * (self.a.abs() / (2.0 * jerk) + 0.5 * dt)
    }

    /// Whether it stands still, with no acceleration.
    pub fn at_rest(&self) -> bool {
        self.v == 0.0 && self.a == 0.0
    }

    /// The motion one period `dt` into a stop as hard as `limits` allow: the
    /// acceleration ramps (at most the jerk limit per second) towards the limit against
    /// the motion, and back to zero just as the speed reaches zero, so that speed and
    /// acceleration end at zero together; from then on it stays at rest where it
    /// stopped. Every step keeps |a| ≤ A, |Δa| ≤ J·dt and |Δv| ≤ A·dt.
    pub fn braked(&self, limits: &BrakeLimits, dt: f64) -> Self {
        let (big_a, jerk) = (limits.acceleration, limits.jerk);
        let step = jerk * dt;
        // The last bit of speed and acceleration is less than a step of the profile:
        // stopping here is within every limit.
        if self.v.abs() <= step * dt && self.a.abs() <= step {
            return Self::rest(self.q + 0.5 * self.v * dt);
        }
        // Mirror so that the motion to be stopped is towards +q.
        let levelled = self.levelled(jerk, dt);
        let sign = if levelled != 0.0 {
            levelled.signum()
        } else {
            self.v.signum()
        };
        let mirrored = Self {
            q: sign * self.q,
            v: sign * self.v,
            a: sign * self.a,
        };
        // The hardest braking whose speed, once levelled off, does not turn negative:
        // the levelled speed grows with the acceleration, so the admissible ones lie
        // above a root, found by bisection.
        let (low, high) = (
            (mirrored.a - step).max(-big_a),
            (mirrored.a + step).min(big_a),
        );
        let keeps_going = |a: f64| mirrored.stepped(a, dt).levelled(jerk, dt) >= 0.0;
        let a = if keeps_going(low) {
            low
        } else if !keeps_going(high) {
            high
        } else {
            let (mut bad, mut good) = (low, high);
            for _ in 0..40 {
                let mid = 0.5 * (bad + good);
                if keeps_going(mid) {
                    good = mid
                } else {
                    bad = mid
                }
            }
            good
        };
        let next = mirrored.stepped(a, dt);
        Self {
            q: sign * next.q,
            v: sign * next.v,
            a: sign * next.a,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.002;
    const LIMITS: BrakeLimits = BrakeLimits {
        acceleration: 100.0,
        jerk: 8000.0,
    };

    /// Brakes `from` until it is at rest; the motions on the way, `from` first.
    fn stop(from: JointMotion) -> Vec<JointMotion> {
        let mut path = vec![from];
        while !path.last().is_some_and(JointMotion::at_rest) {
            let next = path.last().map(|m| m.braked(&LIMITS, DT));
            path.extend(next);
            assert!(path.len() < 10_000, "no stop: {:?}", path.last());
        }
        path
    }

    fn assert_within_limits(path: &[JointMotion]) {
        for pair in path.windows(2) {
            let (before, after) = (pair[0], pair[1]);
            assert!(after.a.abs() <= LIMITS.acceleration + 1e-9, "{after:?}");
            assert!(
                (after.a - before.a).abs() <= LIMITS.jerk * DT * (1.0 + 1e-9),
                "jerk: {before:?} → {after:?}"
            );
            assert!(
                (after.v - before.v).abs() <= LIMITS.acceleration * DT * (1.0 + 1e-9),
                "Δv: {before:?} → {after:?}"
            );
        }
    }

    /// From 2.5 rad/s at rest acceleration, braking at 100 rad/s² with the jerk ramps in
    /// and out takes v/A + A/J (the ramps' average is half the limit) = 25 + 12.5 ms, and
    /// travels v²/(2A) + v·A/(2J) = 31.25 + 15.6 mm; it never reverses.
    #[test]
    fn a_fast_joint_stops_as_the_closed_form_of_the_jerk_limited_profile_says() {
        for direction in [1.0, -1.0] {
            let from = 0.7;
            let path = stop(JointMotion {
                q: from,
                v: 2.5 * direction,
                a: 0.0,
            });
            assert_within_limits(&path);
            let (v, big_a, j) = (2.5, LIMITS.acceleration, LIMITS.jerk);
            let time = (path.len() - 1) as f64 * DT;
            let expected = v / big_a + big_a / j;
            assert!(
                (time - expected).abs() <= 2.0 * DT,
                "{time} s against {expected} s"
            );
            let travel = path.last().map_or(0.0, |m| m.q) - from;
            let expected = direction * (v * v / (2.0 * big_a) + v * big_a / (2.0 * j));
            assert!(
                (travel - expected).abs() <= 0.005,
                "{travel} rad against {expected} rad"
            );
            assert!(
                path.iter().all(|m| m.v * direction >= -1e-9),
                "it never reverses"
            );
            // Each step moves the way its speed says.
            for pair in path.windows(2) {
                let moved = pair[1].q - pair[0].q;
                let mean = 0.5 * (pair[0].v + pair[1].v) * DT;
                assert!((moved - mean).abs() < 1e-5, "{pair:?}");
            }
        }
    }

    /// Accelerating away at the limit when told to stop, it ramps the acceleration down
    /// first (no jump), and still stops without reversing.
    #[test]
    fn a_joint_accelerating_away_ramps_into_the_stop() {
        for (v, a) in [(-1.8, -90.0), (0.3, 100.0), (0.0, 50.0), (1e-3, -100.0)] {
            let path = stop(JointMotion { q: 1.0, v, a });
            assert_within_limits(&path);
            let direction = path[0].levelled(LIMITS.jerk, DT).signum();
            assert!(
                path.iter()
                    .all(|m| m.v * direction >= -LIMITS.jerk * DT * DT),
                "from ({v}, {a}): reversed"
            );
        }
    }

    #[test]
    fn at_rest_it_stays_where_it_is() {
        let rest = JointMotion::rest(0.4);
        assert_eq!(rest.braked(&LIMITS, DT), rest);
    }
}
