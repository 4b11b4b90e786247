//! The contact-aware prior: the stroke that returns a ball to τ_des, worked out from the
//! physics instead of learnt (Mülling et al.'s virtual hitting point, IJRR 2013). Three
//! steps, each invertible in closed form or by a few Newton steps:
//!
//! 1. **Flight.** The velocity the ball must leave the strings with to land on τ_des
//!    under the ball's own drag, clearing the net: for each elevation of a grid, Newton
//!    on speed and azimuth; of those that clear the net by the asked margin, the slowest
//!    (the least the arm must do), its elevation then refined between the grid's steps.
//! 2. **Contact.** The racket moves with the ball's tangential velocity, so that only
//!    the ball's spin slips on the strings. The normal impulse is along the face normal,
//!    the friction impulse j_t (from the spin's slip, contact.rs) across it, so
//!    n ∝ v_out − v_in − j_t: a fixed point in n, found in a few steps from the spinless
//!    n ∝ v_out − v_in. That closes the face against topspin (whose slip throws the ball
//!    up) and opens it against backspin. The racket's speed along n follows from
//!    (v_out − v_r)·n = −e (v_in − v_r)·n. The ball leaves with the spin the friction
//!    left it, and step 1 is flown again with that spin until the two agree.
//! 3. **Arm.** IK puts the head there with the face along n (the roll about n is free:
//!    of all such postures the one nearest the ProMP's mean), and the least-norm q̇ = J_v⁺ v_r
//!    moves it at v_r (the face may turn: the ball meets the strings near their centre,
//!    where turning adds little to their velocity).
//!
//! Each step is a smooth function of the ball and τ_des, none picking among discrete
//! choices: a policy fitted to the prior's strokes interpolates between neighbouring
//! states, and an average of two different strokes that each return the ball to τ_des
//! does not.

use nalgebra::{DVector, Matrix2, Point3, Vector2, Vector3};

use rand::rngs::SmallRng;
use rand::{RngExt, SeedableRng};

use crate::ball::{BallState, FlightModel, ThrowDistribution};
use crate::court::Court;
use crate::hitting::contact::{Incoming, StringContact};
use crate::robot::{Arm, Frame, HittingArea, IkOptions, ModelError, RACKET_HEAD};
use crate::scene::SimConfig;

/// Elevations of the outgoing velocity tried, rad (3° to 60°).
const ELEVATIONS: std::ops::RangeInclusive<u32> = 1..=20;
const ELEVATION_STEP: f64 = 0.0524;

/// Newton on (speed, azimuth) stops when the landing is this close to τ_des, m.
const LANDING_TOLERANCE: f64 = 1e-4;

/// Steps refining the grid's elevation, and when they stop: the net cleared within
/// this of the margin, m, or the elevation settled within this, rad.
const REFINEMENTS: usize = 12;
const CLEARANCE_TOLERANCE: f64 = 1e-4;
const ELEVATION_TOLERANCE: f64 = 1e-5;

/// The fastest ball a stroke is asked to send, m/s.
const MAX_SPEED: f64 = 30.0;

/// Passes of flight and contact for a spinning ball (each flies the spin the last one's
/// contact left), and the change of that spin at which they stop, rad/s.
const SPIN_PASSES: usize = 6;
const SPIN_TOLERANCE: f64 = 0.01;

/// Steps of the fixed point in the face normal, and the change at which they stop.
const NORMAL_STEPS: usize = 30;
const NORMAL_TOLERANCE: f64 = 1e-13;

/// What the prior plans for one ball.
#[derive(Clone, Debug, PartialEq)]
pub struct ReturnPlan {
    /// The ball's velocity leaving the strings.
    pub outgoing: Vector3<f64>,
    /// Its spin leaving them, rad/s: what the flight to τ_des was planned with.
    pub spin: Vector3<f64>,
    /// How far its underside passes over the net, m.
    pub clearance: f64,
    /// The strings' centre, face normal and velocity at the hit (world frame).
    pub racket: RacketState,
    /// ρ = [q; q̇] at the hit.
    pub q: DVector<f64>,
    /// q̇ of ρ.
    pub qd: DVector<f64>,
}

/// The racket at the hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RacketState {
    /// The racket's centre, m.
    pub position: Vector3<f64>,
    /// Its face's unit normal.
    pub normal: Vector3<f64>,
    /// Its velocity, m/s.
    pub velocity: Vector3<f64>,
}

/// Why no plan was found.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum NoPlan {
    /// No flight reaches the target over the net.
    #[error("no flight within {MAX_SPEED} m/s lands on the target over the net")]
    Flight,
    /// The racket state the flight needs is out of the arm's reach.
    #[error("the racket state is out of the arm's reach")]
    Reach,
}

/// The world the prior plans in.
#[derive(Clone, Debug)]
pub struct ContactPrior {
    /// The ball's flight.
    pub flight: FlightModel,
    /// The net and the half a return must land in.
    pub court: Court,
    /// The ball's drag coefficient k, 1/m.
    pub drag: f64,
    /// The ball on the strings (their restitution calibrated to the simulator's contact),
    /// and with it the ball's radius.
    pub strings: StringContact,
    /// The least the ball's underside clears the net by, m.
    pub clearance: f64,
    /// The arm that plays the stroke.
    pub arm: Arm,
    /// Its racket head frame.
    pub head: Frame,
    /// The arm's root in the world (mounted upright).
    pub mount: Vector3<f64>,
}

impl ContactPrior {
    /// The stroke that sends `ball` (as it arrives at the hitting point) to the floor at
    /// `target` (x, y), with the arm's posture near `near`.
    pub fn plan(
        &self,
        ball: &Incoming,
        target: [f64; 2],
        near: &[f64],
    ) -> Result<ReturnPlan, NoPlan> {
        let (outgoing, clearance, racket, spin) = self.flight_and_contact(ball, target)?;
        let (q, qd) = self.joints(&racket, near).ok_or(NoPlan::Reach)?;
        Ok(ReturnPlan {
            outgoing,
            spin,
            clearance,
            racket,
            q,
            qd,
        })
    }

    /// Steps 1 and 2: the outgoing velocity, its clearance, the racket state that gives
    /// it and the spin the ball leaves with, flown with that spin.
    fn flight_and_contact(
        &self,
        ball: &Incoming,
        target: [f64; 2],
    ) -> Result<(Vector3<f64>, f64, RacketState, Vector3<f64>), NoPlan> {
        let mut spin = Vector3::zeros();
        let mut planned = None;
        for _ in 0..SPIN_PASSES {
            let flight = self.flight.with_spin(spin);
            let (outgoing, clearance) = self
                .outgoing_flying(&flight, &ball.position, target)
                .ok_or(NoPlan::Flight)?;
            let (racket, leaving) = self.racket(ball, &outgoing);
            let settled = (leaving - spin).norm() < SPIN_TOLERANCE;
            planned = Some((outgoing, clearance, racket, leaving));
            spin = leaving;
            if settled {
                break;
            }
        }
        planned.ok_or(NoPlan::Flight)
    }

    /// The slowest velocity from `from` that lands on `target` and clears the net by
    /// the margin, and its clearance. The elevation grid finds the slowest clearing
    /// flight to within a step; the elevation is then refined so that it varies
    /// smoothly with the ball and the target (a policy fitted to the prior's strokes
    /// averages neighbouring states' flights, and two flights a grid step apart that
    /// both land on τ_des average to one that does not).
    pub fn outgoing(&self, from: &Vector3<f64>, target: [f64; 2]) -> Option<(Vector3<f64>, f64)> {
        self.outgoing_flying(&self.flight, from, target)
    }

    /// [`Self::outgoing`] for a ball that flies as `flight` says (with its spin).
    fn outgoing_flying(
        &self,
        model: &FlightModel,
        from: &Vector3<f64>,
        target: [f64; 2],
    ) -> Option<(Vector3<f64>, f64)> {
        let goal = Vector2::from(target);
        let flights: Vec<Option<Flight>> = ELEVATIONS
            .map(|k| self.flight_at(model, from, &goal, k as f64 * ELEVATION_STEP, None))
            .collect();
        let clears = |f: &Option<Flight>| f.as_ref().is_some_and(|f| f.clearance >= self.clearance);
        let (best, flight) = flights
            .iter()
            .enumerate()
            .filter(|(_, f)| clears(f))
            .filter_map(|(k, f)| f.as_ref().map(|f| (k, f)))
            .min_by(|a, b| a.1.speed().total_cmp(&b.1.speed()))?;
        let below = best.checked_sub(1).and_then(|k| flights[k].as_ref());
        let above = flights.get(best + 1).and_then(Option::as_ref);
        let refined = match (below, above) {
            // The net decides: the least elevation that clears it by the margin.
            (Some(low), _) if low.clearance < self.clearance => {
                self.clearing_elevation(model, from, &goal, low, flight)
            }
            // Both neighbours clear and are faster: the speed's minimum lies between.
            (Some(low), Some(high)) if clears(&Some(*high)) => {
                self.slowest_elevation(model, from, &goal, low, flight, high)
            }
            _ => None,
        };
        let chosen = refined
            .filter(|r| r.clearance >= self.clearance)
            .unwrap_or(*flight);
        Some((chosen.velocity, chosen.clearance))
    }

    /// The flight at `elevation` that lands on `goal`, Newton started at `start` or at
    /// the vacuum solution.
    fn flight_at(
        &self,
        model: &FlightModel,
        from: &Vector3<f64>,
        goal: &Vector2<f64>,
        elevation: f64,
        start: Option<Vector2<f64>>,
    ) -> Option<Flight> {
        let offset = goal - from.xy();
        let distance = offset.norm();
        let start = match start {
            Some(start) => start,
            None => {
                // The vacuum solution: D = s cos α t, h + D tan α = g D²/(2 s² cos² α).
                let lift = from.z - self.strings.radius + distance * elevation.tan();
                if lift <= 0.0 {
                    return None;
                }
                let speed = (model.gravity * distance * distance
                    / (2.0 * elevation.cos().powi(2) * lift))
                    .sqrt();
                Vector2::new(speed, offset.y.atan2(offset.x))
            }
        };
        let solved = self.solve(model, from, elevation, start, goal)?;
        let velocity = launch(solved, elevation);
        let (_, clearance) = self.trace(model, from, &velocity);
        Some(Flight {
            elevation,
            solved,
            velocity,
            clearance,
        })
    }

    /// The elevation between `low` (short of the margin) and `high` (clearing it) at
    /// which the flight clears the net by exactly the margin: regula falsi (Illinois).
    fn clearing_elevation(
        &self,
        model: &FlightModel,
        from: &Vector3<f64>,
        goal: &Vector2<f64>,
        low: &Flight,
        high: &Flight,
    ) -> Option<Flight> {
        let (mut low, mut high) = (*low, *high);
        let (mut f_low, mut f_high) = (
            low.clearance - self.clearance,
            high.clearance - self.clearance,
        );
        for _ in 0..REFINEMENTS {
            if high.clearance - self.clearance < CLEARANCE_TOLERANCE {
                break;
            }
            let s = f_low / (f_low - f_high);
            let elevation = low.elevation + s * (high.elevation - low.elevation);
            let start = low.solved + (high.solved - low.solved) * s;
            let mid = self.flight_at(model, from, goal, elevation, Some(start))?;
            let f_mid = mid.clearance - self.clearance;
            if f_mid >= 0.0 {
                high = mid;
                f_high = f_mid;
                f_low *= 0.5;
            } else {
                low = mid;
                f_low = f_mid;
                f_high *= 0.5;
            }
        }
        Some(high)
    }

    /// The slowest flight between `low` and `high` about `mid` (the grid's slowest):
    /// successive parabolic interpolation of the speed in the elevation.
    fn slowest_elevation(
        &self,
        model: &FlightModel,
        from: &Vector3<f64>,
        goal: &Vector2<f64>,
        low: &Flight,
        mid: &Flight,
        high: &Flight,
    ) -> Option<Flight> {
        let (mut a, mut b, mut c) = (*low, *mid, *high);
        for _ in 0..REFINEMENTS {
            let (xa, xb, xc) = (a.elevation, b.elevation, c.elevation);
            let (fa, fb, fc) = (a.speed(), b.speed(), c.speed());
            let denominator = (xb - xa) * (fb - fc) - (xb - xc) * (fb - fa);
            if denominator.abs() < 1e-15 {
                break;
            }
            let x = xb
                - 0.5 * ((xb - xa).powi(2) * (fb - fc) - (xb - xc).powi(2) * (fb - fa))
                    / denominator;
            if !(x > xa && x < xc) || (x - xb).abs() < ELEVATION_TOLERANCE {
                break;
            }
            let start = if x < xb {
                a.solved.lerp(&b.solved, (x - xa) / (xb - xa))
            } else {
                b.solved.lerp(&c.solved, (x - xb) / (xc - xb))
            };
            let new = self.flight_at(model, from, goal, x, Some(start))?;
            // Keep the three points bracketing the minimum.
            if new.speed() < fb {
                if x < xb {
                    c = b
                } else {
                    a = b
                }
                b = new;
            } else if x < xb {
                a = new;
            } else {
                c = new;
            }
        }
        Some(b)
    }

    /// Newton on (speed, azimuth) at one elevation, from `start`.
    fn solve(
        &self,
        model: &FlightModel,
        from: &Vector3<f64>,
        elevation: f64,
        start: Vector2<f64>,
        goal: &Vector2<f64>,
    ) -> Option<Vector2<f64>> {
        let landing = |p: Vector2<f64>| self.trace(model, from, &launch(p, elevation)).0;
        let mut p = start;
        for _ in 0..12 {
            let at = landing(p)?;
            let miss = at - goal;
            if miss.norm() < LANDING_TOLERANCE {
                return (p.x > 0.0 && p.x <= MAX_SPEED).then_some(p);
            }
            let (ds, da) = (1e-4 * p.x.max(1.0), 1e-5);
            let by_speed = (landing(p + Vector2::new(ds, 0.0))? - at) / ds;
            let by_azimuth = (landing(p + Vector2::new(0.0, da))? - at) / da;
            let jacobian = Matrix2::from_columns(&[by_speed, by_azimuth]);
            p -= jacobian.lu().solve(&miss)?;
            if !(p.x > 0.0 && p.x <= MAX_SPEED) {
                return None;
            }
        }
        None
    }

    /// Where a ball leaving `from` with `velocity` lands (ignoring the net), and how
    /// far it passes over the net.
    fn trace(
        &self,
        model: &FlightModel,
        from: &Vector3<f64>,
        velocity: &Vector3<f64>,
    ) -> (Option<Vector2<f64>>, f64) {
        let state = BallState::new(*from, *velocity, self.drag);
        let flight = self.court.trace(model, &state, self.strings.radius);
        (flight.landing.map(|l| l.xy()), flight.clearance)
    }

    /// The racket state that turns `ball` into one leaving at `outgoing` (step 2 above),
    /// and the spin the ball leaves with.
    pub fn racket(&self, ball: &Incoming, outgoing: &Vector3<f64>) -> (RacketState, Vector3<f64>) {
        let incoming = ball.velocity;
        let change = outgoing - incoming;
        let mut normal = change.normalize();
        let mut friction = Vector3::zeros();
        for _ in 0..NORMAL_STEPS {
            // With the racket at the ball's tangential velocity, the ball's centre
            // slips nowhere on the strings: the spin's surface does.
            let normal_impulse = change.dot(&normal).max(0.0);
            friction = self.strings.tangential_impulse(
                &normal,
                &Vector3::zeros(),
                &ball.spin,
                normal_impulse,
            );
            let next = (change - friction).normalize();
            let settled = (next - normal).norm() < NORMAL_TOLERANCE;
            normal = next;
            if settled {
                break;
            }
        }
        let e = self.strings.restitution;
        let along = (change - friction).dot(&normal);
        let normal_speed = incoming.dot(&normal) + along / (1.0 + e);
        let tangential = incoming - normal * incoming.dot(&normal);
        let racket = RacketState {
            // The ball's surface, not its centre, meets the strings.
            position: ball.position - normal * self.strings.radius,
            normal,
            velocity: normal * normal_speed + tangential,
        };
        (
            racket,
            ball.spin + self.strings.spin_change(&normal, &friction),
        )
    }

    /// ρ = [q; q̇] that puts the strings in `racket`'s state (step 3 above).
    pub fn joints(
        &self,
        racket: &RacketState,
        near: &[f64],
    ) -> Option<(DVector<f64>, DVector<f64>)> {
        let area = HittingArea {
            shoulder: Point3::origin(),
            ..HittingArea::wam()
        };
        let point = Point3::from(racket.position - self.mount);
        let ik = IkOptions {
            limit_margin: 0.05,
            max_iterations: 600,
            ..IkOptions::default()
        };
        // The posture nearest the ProMP's mean with the face along n, the roll free: a
        // smooth function of the racket state, so that a policy fitted to the prior's
        // strokes can follow it. Started at the mean, or where IK at the nearest of a
        // few fixed rolls ended when the mean is too far for the first.
        let facing = |seed: &[f64]| {
            self.arm.inverse_kinematics_facing(
                &self.head,
                &point.coords,
                &racket.normal,
                near,
                seed,
                &ik,
            )
        };
        let solution = facing(near).ok().or_else(|| {
            let gap = |q: &DVector<f64>| -> f64 {
                q.iter().zip(near).map(|(a, b)| (a - b).powi(2)).sum()
            };
            let (_, fixed) = area
                .solutions(&self.arm, &self.head, &point, &racket.normal, near, &ik)
                .into_iter()
                .min_by(|a, b| gap(&a.1.q).total_cmp(&gap(&b.1.q)))?;
            facing(fixed.q.as_slice()).ok()
        })?;
        let q = solution.q;
        let qd = self
            .arm
            .joint_velocities(q.as_slice(), &self.head, &racket.velocity)?;
        Some((q, qd))
    }
}

impl ContactPrior {
    /// The prior of a scene (its ball, court, gravity, racket and mount) for the arm
    /// of `urdf`, clearing the net by `clearance`.
    pub fn of_scene(scene: &SimConfig, urdf: &str, clearance: f64) -> Result<Self, ModelError> {
        let arm = Arm::from_urdf(urdf, RACKET_HEAD)?;
        let head = arm
            .frame(RACKET_HEAD)
            .cloned()
            .ok_or_else(|| ModelError::NoSuchLink(RACKET_HEAD.into()))?;
        let ball = scene.ball.properties();
        Ok(Self {
            flight: scene.flight(),
            court: scene.court.clone(),
            drag: ball.drag,
            strings: StringContact::new(
                scene.racket.effective_restitution(),
                scene.racket.effective_friction(),
                &ball,
            ),
            clearance,
            arm,
            head,
            mount: Vector3::from(scene.arm.mount),
        })
    }

    /// The racket states the prior asks for on `count` throws of `throws`, each aimed
    /// at a target drawn uniformly in the rectangle `targets` = [x₀, y₀, x₁, y₁]; the
    /// throws it finds no flight for are left out.
    pub fn racket_states(
        &self,
        throws: &ThrowDistribution,
        targets: [f64; 4],
        count: usize,
        seed: u64,
    ) -> Vec<RacketState> {
        let mut rng = SmallRng::seed_from_u64(seed);
        let [x0, y0, x1, y1] = targets;
        (0..count)
            .filter_map(|_| {
                let throw = throws.sample(&self.flight, self.drag, &mut rng);
                let at = self.flight.with_spin(throw.spin).propagate(
                    &throw.launch.to_vector(),
                    throw.flight_time,
                    0.01,
                );
                let target = [rng.random_range(x0..=x1), rng.random_range(y0..=y1)];
                let ball = Incoming {
                    position: Vector3::new(at[0], at[1], at[2]),
                    velocity: Vector3::new(at[3], at[4], at[5]),
                    spin: throw.spin,
                };
                let (_, _, racket, _) = self.flight_and_contact(&ball, target).ok()?;
                Some(racket)
            })
            .collect()
    }
}

/// A flight from the strings that lands on the target, at one elevation.
#[derive(Clone, Copy, Debug)]
struct Flight {
    elevation: f64,
    /// Newton's (speed, azimuth).
    solved: Vector2<f64>,
    velocity: Vector3<f64>,
    clearance: f64,
}

impl Flight {
    fn speed(&self) -> f64 {
        self.solved.x
    }
}

/// The velocity of speed p.x, azimuth p.y and `elevation`.
fn launch(p: Vector2<f64>, elevation: f64) -> Vector3<f64> {
    let (speed, azimuth) = (p.x, p.y);
    let horizontal = speed * elevation.cos();
    Vector3::new(
        horizontal * azimuth.cos(),
        horizontal * azimuth.sin(),
        speed * elevation.sin(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ball::BallProperties;
    use crate::hitting::strike;
    use crate::robot::Racket;
    use nalgebra::Vector6;

    fn prior() -> ContactPrior {
        let urdf = include_str!("../../../config/wam7.urdf");
        let arm = Arm::from_urdf(urdf, RACKET_HEAD).unwrap();
        let head = arm.frame(RACKET_HEAD).unwrap().clone();
        let ball = BallProperties::TABLE_TENNIS;
        ContactPrior {
            flight: FlightModel::new(9.81),
            court: Court::default(),
            drag: ball.drag,
            strings: StringContact::new(0.8, 0.3, &ball),
            clearance: 0.2,
            arm,
            head,
            mount: Vector3::new(0.0, 0.0, 1.3),
        }
    }

    /// The planned flight lands on the target, over the net, as the court judges it.
    #[test]
    fn the_outgoing_velocity_lands_on_the_target_over_the_net() {
        let prior = prior();
        let from = Vector3::new(0.6, 0.1, 1.1);
        for target in [[5.35, 0.0], [4.35, -1.0], [6.35, 1.0], [3.0, 2.0]] {
            let (v, clearance) = prior.outgoing(&from, target).expect("a flight");
            let judged = prior.court.judge(
                &prior.flight,
                &BallState::new(from, v, prior.drag),
                prior.strings.radius,
            );
            assert!(judged.returned(), "{target:?}: {judged:?}");
            let landing = judged.landing.unwrap();
            assert!(
                (landing.xy() - Vector2::from(target)).norm() < 2e-3,
                "{landing}"
            );
            assert!(clearance >= prior.clearance && (clearance - judged.clearance).abs() < 1e-9);
        }
    }

    /// The slowest clearing flight moves smoothly with the target: along 2 m of targets
    /// in 1 cm steps the outgoing velocity changes by less than 3 cm/s per step, where
    /// the elevation grid alone jumps by one of its 3° steps (tens of cm/s at these
    /// speeds); and where the net decides, it is cleared by the margin to a millimetre.
    #[test]
    fn the_outgoing_velocity_follows_the_target_smoothly() {
        let prior = ContactPrior {
            clearance: 0.6,
            ..prior()
        };
        let from = Vector3::new(0.6, 0.1, 1.1);
        let mut before: Option<Vector3<f64>> = None;
        let mut at_margin = 0;
        for step in 0..=200 {
            let target = [4.0 + 0.01 * step as f64, 0.3];
            let (v, clearance) = prior.outgoing(&from, target).expect("a flight");
            assert!(clearance >= prior.clearance);
            at_margin += usize::from(clearance - prior.clearance < 1e-3);
            if let Some(b) = before {
                assert!((v - b).norm() < 0.03, "{target:?}: {b} → {v}");
            }
            before = Some(v);
        }
        assert!(at_margin > 100, "the net decided only {at_margin} of 201");
    }

    /// The pose and twist of a racket in `racket`'s state, not turning.
    fn pose_and_twist(racket: &RacketState) -> (nalgebra::Isometry3<f64>, Vector6<f64>) {
        let rotation =
            nalgebra::UnitQuaternion::rotation_between(&Vector3::z(), &racket.normal).unwrap();
        let v = racket.velocity;
        (
            nalgebra::Isometry3::from_parts(racket.position.into(), rotation),
            Vector6::new(v.x, v.y, v.z, 0.0, 0.0, 0.0),
        )
    }

    fn strung() -> Racket {
        Racket {
            head_link: RACKET_HEAD.into(),
            semi_axes: (0.14, 0.11),
        }
    }

    /// A ball arriving at the hitting point of these tests, spinning at `spin`.
    fn arriving(spin: Vector3<f64>) -> Incoming {
        Incoming {
            position: Vector3::new(0.6, 0.0, 1.1),
            velocity: Vector3::new(-3.5, 0.4, -4.3),
            spin,
        }
    }

    /// The planned racket state, played through the fast contact model, sends the ball
    /// off with the planned velocity and spin, for a ball without spin and with
    /// 150 rad/s about each axis: the fixed point inverts the contact law.
    #[test]
    fn the_racket_state_inverts_the_contact_model() {
        let prior = prior();
        for spin in [
            Vector3::zeros(),
            Vector3::new(0.0, 150.0, 0.0),
            Vector3::new(0.0, -150.0, 0.0),
            Vector3::new(0.0, 0.0, 150.0),
            Vector3::new(150.0, 0.0, 0.0),
        ] {
            let ball = arriving(spin);
            let (outgoing, _) = prior.outgoing(&ball.position, [5.35, 0.5]).unwrap();
            let (racket, leaving) = prior.racket(&ball, &outgoing);
            let (pose, twist) = pose_and_twist(&racket);
            // The ball a radius in front of the strings; its centre point meets them
            // radius / closing speed later, moving with the racket meanwhile.
            let hit = strike(&strung(), &pose, &twist, &ball, &prior.strings, 0.02).expect("a hit");
            assert!(
                (hit.velocity - outgoing).norm() < 1e-9,
                "{spin}: {} vs {outgoing}",
                hit.velocity
            );
            assert!(
                (hit.spin - leaving).norm() < 1e-7,
                "{spin}: {} vs {leaving}",
                hit.spin
            );
            // The centre slides nowhere: the relative velocity is along the normal.
            let relative = ball.velocity - racket.velocity;
            assert!((relative - racket.normal * relative.dot(&racket.normal)).norm() < 1e-9);
        }
    }

    /// Against topspin the face closes (its normal turns down, towards the floor) and
    /// against backspin it opens, as a player's does; the ball, flown with the spin the
    /// strings leave it, lands on the target all the same.
    #[test]
    fn topspin_closes_the_face_backspin_opens_it_and_both_land_on_the_target() {
        let prior = prior();
        let target = [5.35, 0.5];
        let face = |spin_y: f64| {
            let ball = arriving(Vector3::new(0.0, spin_y, 0.0));
            let (outgoing, _, racket, leaving) = prior.flight_and_contact(&ball, target).unwrap();
            let judged = prior.court.judge(
                &prior.flight.with_spin(leaving),
                &BallState::new(ball.position, outgoing, prior.drag),
                prior.strings.radius,
            );
            let landing = judged.landing.expect("a landing").xy();
            assert!(
                (landing - Vector2::from(target)).norm() < 2e-3,
                "{spin_y}: {landing}"
            );
            racket.normal.z
        };
        // The ball flies −x: a spin about −y turns its top forward (topspin).
        let (topspin, none, backspin) = (face(-150.0), face(0.0), face(150.0));
        assert!(
            topspin < none - 0.05 && backspin > none + 0.05,
            "n_z: topspin {topspin}, none {none}, backspin {backspin}"
        );
    }

    /// The arm's ρ puts the head where the racket state says, moving as it says.
    #[test]
    fn the_joints_reach_the_racket_state() {
        let prior = prior();
        let ball = Incoming {
            position: Vector3::new(0.6, 0.2, 1.15),
            velocity: Vector3::new(-3.5, 0.0, -4.3),
            spin: Vector3::zeros(),
        };
        let plan = prior
            .plan(&ball, [5.35, 0.0], &crate::robot::REST)
            .expect("a plan");
        let pose = prior.arm.pose(plan.q.as_slice(), &prior.head);
        let at = pose.translation.vector + prior.mount;
        assert!((at - plan.racket.position).norm() < 1e-4);
        assert!((pose.rotation * Vector3::z() - plan.racket.normal).norm() < 1e-4);
        let twist = prior
            .arm
            .twist(plan.q.as_slice(), plan.qd.as_slice(), &prior.head);
        assert!((twist.fixed_rows::<3>(0) - plan.racket.velocity).norm() < 1e-6);
    }
}
