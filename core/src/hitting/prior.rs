//! The contact-aware prior: the stroke that returns a ball to τ_des, worked out from the
//! physics instead of learnt (Mülling et al.'s virtual hitting point, IJRR 2013). Three
//! steps, each invertible in closed form or by a few Newton steps:
//!
//! 1. **Flight.** The velocity the ball must leave the strings with to land on τ_des
//!    under the ball's own drag, clearing the net: for each elevation of a grid, Newton
//!    on speed and azimuth; of those that clear the net by the asked margin, the slowest
//!    (the least the arm must do).
//! 2. **Contact.** Strings that reverse the normal part of the relative velocity scaled
//!    by the restitution e change the ball's velocity along the face normal only, so the
//!    normal is n ∝ v_out − v_in; the racket's speed along n follows from
//!    (v_out − v_r)·n = −e (v_in − v_r)·n. The racket also moves with the ball's
//!    tangential velocity, so that nothing slides on the strings and their friction has
//!    nothing to act on — the fast model and rapier's frictional contact then agree.
//! 3. **Arm.** IK puts the head there with the face along n (the roll about n is free:
//!    the solution nearest the ProMP's mean posture wins), and the least-norm q̇ = J_v⁺ v_r
//!    moves it at v_r (the face may turn: the ball meets the strings near their centre,
//!    where turning adds little to their velocity).

use nalgebra::{DVector, Matrix2, Point3, Vector2, Vector3};

use rand::rngs::SmallRng;
use rand::{RngExt, SeedableRng};

use crate::ball::{BallState, FlightModel, ThrowDistribution};
use crate::court::Court;
use crate::robot::{Arm, Frame, HittingArea, IkOptions, ModelError, RACKET_HEAD};
use crate::scene::SimConfig;

/// Elevations of the outgoing velocity tried, rad (3° to 60°).
const ELEVATIONS: std::ops::RangeInclusive<u32> = 1..=20;
const ELEVATION_STEP: f64 = 0.0524;

/// Newton on (speed, azimuth) stops when the landing is this close to τ_des, m.
const LANDING_TOLERANCE: f64 = 1e-3;

/// The fastest ball a stroke is asked to send, m/s.
const MAX_SPEED: f64 = 30.0;

/// What the prior plans for one ball.
#[derive(Clone, Debug, PartialEq)]
pub struct ReturnPlan {
    /// The ball's velocity leaving the strings.
    pub outgoing: Vector3<f64>,
    /// How far its underside passes over the net, m.
    pub clearance: f64,
    /// The strings' centre, face normal and velocity at the hit (world frame).
    pub racket: RacketState,
    /// ρ = [q; q̇] at the hit.
    pub q: DVector<f64>,
    pub qd: DVector<f64>,
}

/// The racket at the hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RacketState {
    pub position: Vector3<f64>,
    pub normal: Vector3<f64>,
    pub velocity: Vector3<f64>,
}

/// Why no plan was found.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum NoPlan {
    #[error("no flight within {MAX_SPEED} m/s lands on the target over the net")]
    Flight,
    #[error("the racket state is out of the arm's reach")]
    Reach,
}

/// The world the prior plans in.
#[derive(Clone, Debug)]
pub struct ContactPrior {
    pub flight: FlightModel,
    pub court: Court,
    /// The ball's radius, m, and drag, 1/m.
    pub radius: f64,
    pub drag: f64,
    /// The strings' effective restitution (calibrated to the simulator's contact).
    pub restitution: f64,
    /// The least the ball's underside clears the net by, m.
    pub clearance: f64,
    pub arm: Arm,
    pub head: Frame,
    /// The arm's root in the world (mounted upright).
    pub mount: Vector3<f64>,
}

impl ContactPrior {
    /// The stroke that sends the ball arriving at `ball` with `velocity` to the floor
    /// at `target` (x, y), with the arm's posture near `near`.
    pub fn plan(
        &self,
        ball: &Vector3<f64>,
        velocity: &Vector3<f64>,
        target: [f64; 2],
        near: &[f64],
    ) -> Result<ReturnPlan, NoPlan> {
        let (outgoing, clearance) = self.outgoing(ball, target).ok_or(NoPlan::Flight)?;
        let racket = self.racket(ball, velocity, &outgoing);
        let (q, qd) = self.joints(&racket, near).ok_or(NoPlan::Reach)?;
        Ok(ReturnPlan {
            outgoing,
            clearance,
            racket,
            q,
            qd,
        })
    }

    /// The slowest velocity from `from` that lands on `target` and clears the net by
    /// the margin, and its clearance.
    pub fn outgoing(&self, from: &Vector3<f64>, target: [f64; 2]) -> Option<(Vector3<f64>, f64)> {
        let goal = Vector2::from(target);
        let offset = goal - from.xy();
        let distance = offset.norm();
        let height = from.z - self.radius;
        let mut best: Option<(Vector3<f64>, f64)> = None;
        for k in ELEVATIONS {
            let elevation = k as f64 * ELEVATION_STEP;
            // The vacuum solution starts Newton: D = s cos α t, h + D tan α = g D²/(2 s² cos² α).
            let lift = height + distance * elevation.tan();
            if lift <= 0.0 {
                continue;
            }
            let speed = (self.flight.gravity * distance * distance
                / (2.0 * elevation.cos().powi(2) * lift))
                .sqrt();
            let start = Vector2::new(speed, offset.y.atan2(offset.x));
            let Some(solved) = self.solve(from, elevation, start, &goal) else {
                continue;
            };
            let velocity = launch(solved, elevation);
            let (_, clearance) = self.trace(from, &velocity);
            if clearance >= self.clearance && best.is_none_or(|(b, _)| velocity.norm() < b.norm()) {
                best = Some((velocity, clearance));
            }
        }
        best
    }

    /// Newton on (speed, azimuth) at one elevation, from `start`.
    fn solve(
        &self,
        from: &Vector3<f64>,
        elevation: f64,
        start: Vector2<f64>,
        goal: &Vector2<f64>,
    ) -> Option<Vector2<f64>> {
        let landing = |p: Vector2<f64>| self.trace(from, &launch(p, elevation)).0;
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
    fn trace(&self, from: &Vector3<f64>, velocity: &Vector3<f64>) -> (Option<Vector2<f64>>, f64) {
        let state = BallState::new(*from, *velocity, self.drag);
        let flight = self.court.trace(&self.flight, &state, self.radius);
        (flight.landing.map(|l| l.xy()), flight.clearance)
    }

    /// The racket state at `ball` that turns `incoming` into `outgoing` (step 2 above).
    pub fn racket(
        &self,
        ball: &Vector3<f64>,
        incoming: &Vector3<f64>,
        outgoing: &Vector3<f64>,
    ) -> RacketState {
        let normal = (outgoing - incoming).normalize();
        let e = self.restitution;
        let normal_speed = (outgoing.dot(&normal) + e * incoming.dot(&normal)) / (1.0 + e);
        let tangential = incoming - normal * incoming.dot(&normal);
        RacketState {
            // The ball's surface, not its centre, meets the strings.
            position: ball - normal * self.radius,
            normal,
            velocity: normal * normal_speed + tangential,
        }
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
            ..IkOptions::default()
        };
        // From the ProMP's mean posture only, and the solution nearest it: the posture
        // family the demonstrations share.
        let gap =
            |q: &DVector<f64>| -> f64 { q.iter().zip(near).map(|(a, b)| (a - b).powi(2)).sum() };
        let (_, solution) = area
            .solutions(&self.arm, &self.head, &point, &racket.normal, near, &ik)
            .into_iter()
            .min_by(|a, b| gap(&a.1.q).total_cmp(&gap(&b.1.q)))?;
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
            flight: FlightModel::new(scene.physics.gravity),
            court: scene.court.clone(),
            radius: ball.radius,
            drag: ball.drag,
            restitution: scene.racket.effective_restitution(),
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
                let at = self
                    .flight
                    .propagate(&throw.launch.to_vector(), throw.flight_time, 0.01);
                let target = [rng.random_range(x0..=x1), rng.random_range(y0..=y1)];
                let ball = Vector3::new(at[0], at[1], at[2]);
                let (outgoing, _) = self.outgoing(&ball, target)?;
                Some(self.racket(&ball, &Vector3::new(at[3], at[4], at[5]), &outgoing))
            })
            .collect()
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
            radius: ball.radius,
            drag: ball.drag,
            restitution: 0.8,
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
                prior.radius,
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

    /// The planned racket state, played through the fast contact model, sends the ball
    /// off with the planned velocity: the closed form inverts the contact law.
    #[test]
    fn the_racket_state_inverts_the_contact_model() {
        let prior = prior();
        let ball = Vector3::new(0.6, 0.0, 1.1);
        let incoming = Vector3::new(-3.5, 0.4, -4.3);
        let (outgoing, _) = prior.outgoing(&ball, [5.35, 0.5]).unwrap();
        let racket = prior.racket(&ball, &incoming, &outgoing);
        let rotation =
            nalgebra::UnitQuaternion::rotation_between(&Vector3::z(), &racket.normal).unwrap();
        let pose = nalgebra::Isometry3::from_parts(racket.position.into(), rotation);
        let twist = Vector6::new(
            racket.velocity.x,
            racket.velocity.y,
            racket.velocity.z,
            0.0,
            0.0,
            0.0,
        );
        let strings = Racket {
            head_link: RACKET_HEAD.into(),
            semi_axes: (0.14, 0.11),
        };
        // The ball a radius in front of the strings; its centre point meets them
        // radius / closing speed later, moving with the racket meanwhile.
        let hit = strike(&strings, &pose, &twist, &ball, &incoming, 0.8, 0.02).expect("a hit");
        assert!(
            (hit.velocity - outgoing).norm() < 1e-9,
            "{} vs {outgoing}",
            hit.velocity
        );
        // Nothing slides: the relative velocity is along the normal.
        let relative = incoming - racket.velocity;
        assert!((relative - racket.normal * relative.dot(&racket.normal)).norm() < 1e-9);
    }

    /// The arm's ρ puts the head where the racket state says, moving as it says.
    #[test]
    fn the_joints_reach_the_racket_state() {
        let prior = prior();
        let ball = Vector3::new(0.6, 0.2, 1.15);
        let plan = prior
            .plan(
                &ball,
                &Vector3::new(-3.5, 0.0, -4.3),
                [5.35, 0.0],
                &crate::robot::REST,
            )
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
