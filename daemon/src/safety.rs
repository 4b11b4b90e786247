//! The last word on every setpoint. What leaves it is a motion a joint can follow:
//! inside the joint ranges less a margin, within the velocity, acceleration and jerk
//! limits, and consistent with itself — each tick's q, q̇ and q̈ are one constant-
//! acceleration step on from the last (q' = q + q̇·Δt + q̈'·Δt²/2, q̇' = q̇ + q̈'·Δt), so
//! a backend that follows q, or q̇, or differentiates q, sees the same motion.
//!
//! A plan that already is such a motion passes unchanged, to the bit. One that is not —
//! a jump, a stroke faster than a joint may go, a stroke that heads for the end of a
//! joint's range — is followed as closely as the limits allow: the filter brakes early
//! enough to stop at the range's margin (never pointing further out at it), and closes
//! the gap to the plan no faster than it could stop at zero lag, then passes the plan
//! again once it is back on it.
//!
//! Written by hand: online trajectory generators (Ruckig and its Rust port) plan to a
//! target state, not along a moving plan, and have no position range in their open
//! editions; this is a few lines of kinematics per joint, and it allocates nothing.

use rally_core::robot::{Arm, BrakeLimits, DOF, JointMotion, StopPlanner};

/// A setpoint with a NaN or an infinity.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct NonFinite;

/// What each joint may do: its range (less the margin), speed, acceleration and jerk.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    pub lower: [f64; DOF],
    pub upper: [f64; DOF],
    pub velocity: [f64; DOF],
    pub acceleration: [f64; DOF],
    pub jerk: [f64; DOF],
}

impl Limits {
    /// The arm's ranges less `margin` and its velocity limits (URDF), with the given
    /// acceleration and jerk limits.
    pub fn of(arm: &Arm, margin: f64, acceleration: &[f64; DOF], jerk: &[f64; DOF]) -> Self {
        Self {
            lower: std::array::from_fn(|j| arm.joints[j].lower + margin),
            upper: std::array::from_fn(|j| arm.joints[j].upper - margin),
            velocity: std::array::from_fn(|j| arm.joints[j].velocity),
            acceleration: *acceleration,
            jerk: *jerk,
        }
    }
}

/// How far a passing plan may stray from one constant-jerk step before it is followed
/// rather than passed: well below what a joint controller notices, well above a smooth
/// stroke's own discretisation (the change of its jerk over Δt⁴).
const PASS_POSITION: f64 = 2e-6;
const PASS_VELOCITY: f64 = 2e-3;

/// Gains of the follower, 1/s: it closes a position gap with the outer one and its speed
/// gap with the inner one (four times faster, so the cascade does not ring).
const CLOSE_POSITION: f64 = 40.0;
const CLOSE_VELOCITY: f64 = 200.0;
/// The share of the acceleration limit the follower plans to brake with: the rest
/// covers the jerk-limited ramp into braking.
const BRAKING_SHARE: f64 = 0.3;

pub struct Safety {
    limits: Limits,
    dt: f64,
    last: [JointMotion; DOF],
    /// Whether each joint is passing its plan unchanged.
    passing: [bool; DOF],
    /// How hard a controlled stop may brake (the limits, along the arm's path within
    /// its torques), and the limits of the stop under way.
    stop: StopPlanner,
    braking: [BrakeLimits; DOF],
}

impl Safety {
    /// Starts at rest at `q`; [`Self::reset`] seeds it from the measured arm. A stop
    /// brakes within the limits along the arm's path, its torques within
    /// `stop_torque_share` of `arm`'s effort limits.
    pub fn new(
        limits: Limits,
        period: f64,
        q: &[f64; DOF],
        arm: &Arm,
        stop_torque_share: f64,
    ) -> Self {
        let caps = std::array::from_fn(|j| BrakeLimits {
            acceleration: limits.acceleration[j],
            jerk: limits.jerk[j],
        });
        let mut safety = Self {
            limits,
            dt: period,
            last: [JointMotion::default(); DOF],
            passing: [false; DOF],
            stop: StopPlanner::new(Some(arm), stop_torque_share, caps),
            braking: caps,
        };
        safety.reset(q, &[0.0; DOF]);
        safety
    }

    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// The position of the last setpoint.
    pub fn last_position(&self) -> [f64; DOF] {
        std::array::from_fn(|j| self.last[j].q)
    }

    /// The next setpoint starts from the arm as measured: at `q`, moving at `qd`, with
    /// no acceleration (the first command, and the first after a hold).
    pub fn reset(&mut self, q: &[f64; DOF], qd: &[f64; DOF]) {
        for j in 0..DOF {
            self.last[j] = JointMotion {
                q: q[j],
                v: qd[j],
                a: 0.0,
            };
        }
        self.passing = [false; DOF];
    }

    /// Starts a controlled stop from the arm as `measured` (q, q̇), the acceleration
    /// carried on from the last setpoint's, or else from the last setpoint: how hard
    /// each joint may brake is planned here, once (no allocation).
    pub fn start_stop(&mut self, measured: Option<(&[f64; DOF], &[f64; DOF])>) {
        if let Some((q, qd)) = measured {
            for j in 0..DOF {
                self.last[j].q = q[j];
                self.last[j].v = qd[j];
            }
        }
        let (q, qd, qdd) = (
            std::array::from_fn(|j| self.last[j].q),
            std::array::from_fn(|j| self.last[j].v),
            std::array::from_fn(|j| self.last[j].a),
        );
        self.braking = self.stop.limits(&q, &qd, &qdd);
        self.passing = [false; DOF];
    }

    /// The next setpoint of the stop: each joint brakes from its last setpoint as the
    /// stop was planned, and stays where it stopped.
    pub fn brake(&mut self, q: &mut [f64; DOF], qd: &mut [f64; DOF], qdd: &mut [f64; DOF]) {
        for j in 0..DOF {
            let next = self.last[j].braked(&self.braking[j], self.dt);
            (q[j], qd[j], qdd[j]) = (next.q, next.v, next.a);
            self.last[j] = next;
        }
    }

    /// Whether the last setpoint stands still: a stop has ended.
    pub fn at_rest(&self) -> bool {
        self.last.iter().all(JointMotion::at_rest)
    }

    /// Turns the plan (q, q̇, q̈) into the next setpoint, in place; refused (and nothing
    /// changed) when anything is not finite.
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
            let joint = Joint::of(&self.limits, j, self.dt);
            let plan = JointMotion {
                q: q[j],
                v: qd[j],
                a: qdd[j],
            };
            let last = self.last[j];
            let next = if joint.passes(&last, &plan) {
                self.passing[j] = true;
                plan
            } else {
                self.passing[j] = false;
                joint.follow(&last, &plan)
            };
            (q[j], qd[j], qdd[j]) = (next.q, next.v, next.a);
            self.last[j] = next;
        }
        Ok(())
    }
}

/// One joint's limits, for one tick.
struct Joint {
    lower: f64,
    upper: f64,
    velocity: f64,
    acceleration: f64,
    jerk: f64,
    dt: f64,
}

impl Joint {
    fn of(limits: &Limits, j: usize, dt: f64) -> Self {
        Self {
            lower: limits.lower[j],
            upper: limits.upper[j],
            velocity: limits.velocity[j],
            acceleration: limits.acceleration[j],
            jerk: limits.jerk[j],
            dt,
        }
    }

    /// The motion one step on from `last`, its acceleration going linearly to `a`.
    fn step(&self, last: &JointMotion, a: f64) -> JointMotion {
        last.stepped(a, self.dt)
    }

    /// Whether `plan` is itself a motion this joint can follow from `last`: one step on,
    /// within every limit, and able to stop before the range's ends.
    fn passes(&self, last: &JointMotion, plan: &JointMotion) -> bool {
        let stepped = self.step(last, plan.a);
        (plan.q - stepped.q).abs() <= PASS_POSITION
            && (plan.v - stepped.v).abs() <= PASS_VELOCITY
            && (plan.v - last.v).abs() <= self.acceleration * self.dt
            && (plan.a - last.a).abs() <= self.jerk * self.dt * (1.0 + 1e-12)
            && self.admissible(plan)
    }

    /// Within the limits, and able to keep within them: the speed can level off below
    /// the limit, and the joint can stop before either end of its range.
    fn admissible(&self, m: &JointMotion) -> bool {
        m.a.abs() <= self.acceleration
            && self.speed_headroom(m) >= 0.0
            && self.range_headroom(m) >= 0.0
    }

    /// The smaller margin to the speed limit once the acceleration is ramped to zero.
    fn speed_headroom(&self, m: &JointMotion) -> f64 {
        self.velocity - self.levelled(m).abs()
    }

    /// The speed once the acceleration is ramped to zero as fast as the jerk allows.
    fn levelled(&self, m: &JointMotion) -> f64 {
        m.levelled(self.jerk, self.dt)
    }

    /// The smaller margin to either end of the range once the joint has braked to rest.
    fn range_headroom(&self, m: &JointMotion) -> f64 {
        let up = self.upper - (m.q + self.stopping(m.v, m.a));
        let down = (m.q - self.stopping(-m.v, -m.a)) - self.lower;
        up.min(down)
    }

    /// How far a joint moving at `v` with acceleration `a` still travels in +q while it
    /// brakes as hard as the limits allow (jerk −J down to −A, then −A), plus one step.
    fn stopping(&self, v: f64, a: f64) -> f64 {
        let (big_a, j, dt) = (self.acceleration, self.jerk, self.dt);
        // The speed peaks while the acceleration ramps down to zero.
        let (v, a, ahead) = if a > 0.0 {
            let t = a / j;
            (
                v + 0.5 * a * t,
                0.0,
                v * t + 0.5 * a * t * t - j * t * t * t / 6.0,
            )
        } else {
            (v, a, 0.0)
        };
        if v <= 0.0 {
            return ahead.max(0.0) + v.max(0.0) * dt;
        }
        // Ramp from a (≤ 0) to −A, then hold −A until the speed is gone.
        let ramp = (a + big_a) / j;
        let v_end = v + a * ramp - 0.5 * j * ramp * ramp;
        let braking = if v_end <= 0.0 {
            // Stopped during the ramp: v + a·t − J·t²/2 = 0.
            let t = (a + (a * a + 2.0 * j * v).sqrt()) / j;
            v * t + 0.5 * a * t * t - j * t * t * t / 6.0
        } else {
            v * ramp + 0.5 * a * ramp * ramp - j * ramp * ramp * ramp / 6.0
                + v_end * v_end / (2.0 * big_a)
        };
        ahead + braking + v * dt
    }

    /// The next motion towards `plan` from `last`, within every limit.
    fn follow(&self, last: &JointMotion, plan: &JointMotion) -> JointMotion {
        let (big_a, dt) = (self.acceleration, self.dt);
        // The acceleration the follower wants: the plan's, plus what closes the gap to
        // where the plan's acceleration alone would leave it — in speed, and in position
        // at a closing speed no faster than it could brake from.
        let predicted = self.step(last, plan.a);
        let gap = plan.q - predicted.q;
        let braking = BRAKING_SHARE * big_a;
        let closing =
            gap.signum() * (CLOSE_POSITION * gap.abs()).min((2.0 * braking * gap.abs()).sqrt());
        let wanted = plan.a + CLOSE_VELOCITY * (plan.v + closing - predicted.v);
        // What is allowed: the jerk and acceleration limits, then whatever keeps the
        // speed and range headroom (both grow as a falls, so each bounds a from above;
        // the mirrored checks bound it from below).
        let step = self.jerk * dt;
        let (mut low, mut high) = ((last.a - step).max(-big_a), (last.a + step).min(big_a));
        let up_ok = |a: f64| {
            let m = self.step(last, a);
            self.levelled(&m) <= self.velocity && m.q + self.stopping(m.v, m.a) <= self.upper
        };
        let down_ok = |a: f64| {
            let m = self.step(last, a);
            self.levelled(&m) >= -self.velocity && m.q - self.stopping(-m.v, -m.a) >= self.lower
        };
        high = largest(low, high, up_ok);
        low = smallest(low, high, down_ok);
        let next = self.step(last, wanted.clamp(low, high));
        // Creeping up to an end of the range, it arrives and stops there.
        for end in [self.lower, self.upper] {
            if (next.q - end).abs() < 1e-6 && next.v.abs() < 1e-4 && next.a.abs() < step {
                return JointMotion {
                    q: end,
                    v: 0.0,
                    a: 0.0,
                };
            }
        }
        // The backstop: never outside the range, whatever the start.
        if next.q > self.upper || next.q < self.lower {
            let q = next.q.clamp(self.lower, self.upper);
            let v = (q - last.q) / dt;
            return JointMotion {
                q,
                v,
                a: (v - last.v) / dt,
            };
        }
        next
    }
}

/// The largest a in [low, high] with `ok(a)`, for `ok` true below some point (low when
/// none is: braking as hard as allowed is the best there is).
fn largest(low: f64, high: f64, ok: impl Fn(f64) -> bool) -> f64 {
    if ok(high) {
        return high;
    }
    if !ok(low) {
        return low;
    }
    let (mut good, mut bad) = (low, high);
    for _ in 0..30 {
        let mid = 0.5 * (good + bad);
        if ok(mid) { good = mid } else { bad = mid }
    }
    good
}

/// The smallest a in [low, high] with `ok(a)`, for `ok` true above some point.
fn smallest(low: f64, high: f64, ok: impl Fn(f64) -> bool) -> f64 {
    -largest(-high, -low, |a| ok(-a))
}

#[cfg(test)]
mod tests {
    use super::*;

    const PERIOD: f64 = 0.002;
    const ACCELERATION: f64 = 100.0;
    const JERK: f64 = 8000.0;

    fn limits() -> Limits {
        let (arm, _) = rally_testkit::fixtures::arm();
        Limits::of(&arm, 0.02, &[ACCELERATION; DOF], &[JERK; DOF])
    }

    /// Filters `plan(t)`'s setpoints for `ticks` ticks from rest at plan(0); returns
    /// (q, q̇, q̈) of each.
    fn play(
        safety: &mut Safety,
        ticks: usize,
        plan: impl Fn(f64) -> ([f64; DOF], [f64; DOF], [f64; DOF]),
    ) -> Vec<[[f64; DOF]; 3]> {
        safety.reset(&plan(0.0).0, &plan(0.0).1);
        (1..=ticks)
            .map(|k| {
                let (mut q, mut qd, mut qdd) = plan(k as f64 * PERIOD);
                safety.filter(&mut q, &mut qd, &mut qdd).unwrap();
                [q, qd, qdd]
            })
            .collect()
    }

    /// Every joint stays within its limits and its setpoints are one consistent motion.
    fn assert_within_limits(limits: &Limits, played: &[[[f64; DOF]; 3]]) {
        for (k, window) in played.windows(3).enumerate() {
            let [before, now, after] = [&window[0], &window[1], &window[2]];
            for j in 0..DOF {
                let (q, v, a) = (now[0][j], now[1][j], now[2][j]);
                assert!(
                    q >= limits.lower[j] - 1e-12 && q <= limits.upper[j] + 1e-12,
                    "tick {k} joint {j}: q {q}"
                );
                assert!(
                    v.abs() <= limits.velocity[j] + 1e-9,
                    "tick {k} joint {j}: q̇ {v}"
                );
                assert!(a.abs() <= ACCELERATION + 1e-9, "tick {k} joint {j}: q̈ {a}");
                assert!(
                    (a - before[2][j]).abs() <= JERK * PERIOD + 1e-9,
                    "tick {k} joint {j}: jerk"
                );
                let central = (after[0][j] - before[0][j]) / (2.0 * PERIOD);
                assert!(
                    (v - central).abs() <= 0.01,
                    "tick {k} joint {j}: q̇ {v} against the central difference {central}"
                );
                let change = (now[1][j] - before[1][j]) / PERIOD;
                assert!(
                    change.abs() <= ACCELERATION + 1e-9,
                    "tick {k} joint {j}: Δq̇/Δt {change}"
                );
            }
        }
    }

    #[test]
    fn a_stroke_inside_the_limits_passes_unchanged() {
        // 0.3 rad at 1.5 Hz: peak speed 2.8 rad/s, acceleration 27 rad/s², jerk 250 rad/s³.
        let w = std::f64::consts::TAU * 1.5;
        let stroke = |t: f64| {
            let (s, c) = (w * t).sin_cos();
            (
                std::array::from_fn(|j| REST_LIKE[j] + 0.3 * (1.0 - c)),
                [0.3 * w * s; DOF],
                [0.3 * w * w * c; DOF],
            )
        };
        let mut safety = Safety::new(
            limits(),
            PERIOD,
            &REST_LIKE,
            &rally_testkit::fixtures::arm().0,
            0.5,
        );
        // From rest the stroke's acceleration (27 rad/s²) is more than one tick's jerk:
        // it is followed at first, and passed unchanged once caught up.
        let played = play(&mut safety, 750, stroke);
        assert_within_limits(safety.limits(), &played);
        let caught_up = played
            .iter()
            .enumerate()
            .position(|(k, p)| {
                let planned = stroke((k + 1) as f64 * PERIOD);
                p[0] == planned.0 && p[1] == planned.1 && p[2] == planned.2
            })
            .expect("it catches up");
        assert!(caught_up < 200, "caught up at tick {caught_up}");
        for (k, setpoint) in played.iter().enumerate().skip(caught_up) {
            let planned = stroke((k + 1) as f64 * PERIOD);
            assert_eq!(setpoint[0], planned.0, "tick {}", k + 1);
        }
    }

    /// Away from every joint's range end, for the jumps below.
    const REST_LIKE: [f64; DOF] = [0.0, 0.0, 0.0, 1.0, -1.5, 0.0, 0.0];

    #[test]
    fn a_jump_is_played_within_the_limits_and_arrives_without_overshoot() {
        let mut safety = Safety::new(
            limits(),
            PERIOD,
            &REST_LIKE,
            &rally_testkit::fixtures::arm().0,
            0.5,
        );
        let target: [f64; DOF] = std::array::from_fn(|j| REST_LIKE[j] + 0.5);
        let played = play(&mut safety, 600, |t| {
            (
                if t > 0.0 { target } else { REST_LIKE },
                [0.0; DOF],
                [0.0; DOF],
            )
        });
        assert_within_limits(safety.limits(), &played);
        let overshoot = played
            .iter()
            .flat_map(|p| (0..DOF).map(move |j| p[0][j] - target[j]))
            .fold(0.0f64, f64::max);
        assert!(overshoot <= 1e-3, "overshoot {overshoot} rad");
        // 0.5 rad at 100 rad/s² takes 2·√(0.5/100) = 0.14 s bang-bang; braking gently
        // and closing the last millimetres exponentially takes a few times that.
        let arrived = played.iter().position(|p| p[0] == target);
        assert!(
            arrived.is_some_and(|k| (70..=400).contains(&k)),
            "arrived at tick {arrived:?}"
        );
        assert!(
            played[arrived.unwrap_or(0)..]
                .iter()
                .all(|p| p[0] == target)
        );
    }

    #[test]
    fn a_plan_beyond_the_range_is_braked_to_a_stop_at_its_margin() {
        let limits = limits();
        let mut safety = Safety::new(
            limits,
            PERIOD,
            &REST_LIKE,
            &rally_testkit::fixtures::arm().0,
            0.5,
        );
        // Every joint driven at 3 rad/s straight through its upper end.
        let played = play(&mut safety, 1500, |t| {
            (
                std::array::from_fn(|j| REST_LIKE[j] + 3.0 * t),
                [3.0; DOF],
                [0.0; DOF],
            )
        });
        assert_within_limits(&limits, &played);
        for j in 0..DOF {
            let last = played.last().unwrap();
            assert!(
                (last[0][j] - limits.upper[j]).abs() < 1e-3,
                "joint {j} ends at {}",
                last[0][j]
            );
            assert!(
                last[1][j].abs() < 1e-3,
                "joint {j} still moving at {}",
                last[1][j]
            );
            // At the margin it never points further out.
            for p in &played {
                if p[0][j] >= limits.upper[j] - 1e-9 {
                    assert!(
                        p[1][j] <= 1e-9,
                        "joint {j} at the margin moving out at {}",
                        p[1][j]
                    );
                }
            }
        }
    }

    #[test]
    fn a_start_away_from_the_plan_moving_fast_stays_within_the_limits() {
        let limits = limits();
        let mut safety = Safety::new(
            limits,
            PERIOD,
            &REST_LIKE,
            &rally_testkit::fixtures::arm().0,
            0.5,
        );
        // Measured 1.8 rad from the plan and moving at 4 rad/s the other way.
        let start: [f64; DOF] = std::array::from_fn(|j| REST_LIKE[j] - 1.0);
        safety.reset(&start, &[-4.0; DOF]);
        let mut played = vec![[start, [-4.0; DOF], [0.0; DOF]]];
        for _ in 0..1000 {
            let (mut q, mut qd, mut qdd) = (REST_LIKE, [0.0; DOF], [0.0; DOF]);
            safety.filter(&mut q, &mut qd, &mut qdd).unwrap();
            played.push([q, qd, qdd]);
        }
        assert_within_limits(&limits, &played);
        assert_eq!(played.last().unwrap()[0], REST_LIKE);
    }

    proptest::proptest! {
        /// Whatever the start and whatever the plan — jumps, strokes too fast, strokes
        /// through the ends of the ranges — every setpoint is within the limits and one
        /// consistent motion with the next.
        #[test]
        fn any_plan_from_any_start_stays_within_the_limits(
            start in proptest::array::uniform7(-1.0f64..1.0),
            speed in proptest::array::uniform7(-6.0f64..6.0),
            amplitude in proptest::array::uniform7(0.0f64..4.0),
            frequency in proptest::array::uniform7(0.1f64..4.0),
            jump in proptest::array::uniform7(-2.0f64..2.0),
            jump_at in 0usize..400,
        ) {
            let limits = limits();
            let mut safety = Safety::new(limits, PERIOD, &REST_LIKE, &rally_testkit::fixtures::arm().0, 0.5);
            let start: [f64; DOF] = std::array::from_fn(|j| {
                (REST_LIKE[j] + start[j]).clamp(limits.lower[j], limits.upper[j])
            });
            let speed: [f64; DOF] = std::array::from_fn(|j| speed[j].clamp(-limits.velocity[j], limits.velocity[j]));
            safety.reset(&start, &speed);
            let mut played = vec![[start, speed, [0.0; DOF]]];
            for k in 1..=800usize {
                let t = k as f64 * PERIOD;
                let offset = |j: usize| if k >= jump_at { jump[j] } else { 0.0 };
                let w: [f64; DOF] = std::array::from_fn(|j| std::f64::consts::TAU * frequency[j]);
                let mut q: [f64; DOF] = std::array::from_fn(|j| REST_LIKE[j] + offset(j) + amplitude[j] * (w[j] * t).sin());
                let mut qd: [f64; DOF] = std::array::from_fn(|j| amplitude[j] * w[j] * (w[j] * t).cos());
                let mut qdd: [f64; DOF] = std::array::from_fn(|j| -amplitude[j] * w[j] * w[j] * (w[j] * t).sin());
                safety.filter(&mut q, &mut qd, &mut qdd).unwrap();
                played.push([q, qd, qdd]);
            }
            assert_within_limits(&limits, &played);
        }
    }

    #[test]
    fn non_finite_setpoints_are_refused() {
        let mut safety = Safety::new(
            limits(),
            PERIOD,
            &REST_LIKE,
            &rally_testkit::fixtures::arm().0,
            0.5,
        );
        let (mut q, mut qd, mut qdd) = ([f64::NAN; DOF], [0.0; DOF], [0.0; DOF]);
        assert_eq!(safety.filter(&mut q, &mut qd, &mut qdd), Err(NonFinite));
    }
}
