//! Where a ball meets the moving racket and how it leaves: the kinematic contact model of
//! the learner's fast evaluation and of the prior. The racket is a rigid ellipse moving
//! with the head's twist; the ball a point on its way, a sphere at the contact. The
//! normal component of the relative velocity reverses, scaled by the restitution; the
//! strings' Coulomb friction acts on the ball's surface where it slips on them, so a
//! spinning ball leaves with its velocity and its spin changed (`StringContact`).

use nalgebra::{Isometry3, Point3, Vector3, Vector6};

use crate::ball::BallProperties;
use crate::robot::Racket;

/// A ball leaving the strings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Strike {
    /// Time of the contact relative to the instant the racket pose was taken, s.
    pub delay: f64,
    /// The contact point, world frame.
    pub point: Vector3<f64>,
    /// The ball's velocity just after the contact.
    pub velocity: Vector3<f64>,
    /// Its spin just after the contact, rad/s.
    pub spin: Vector3<f64>,
}

/// A ball on its way to the strings: where it is, how fast it flies and spins.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Incoming {
    /// m, world frame.
    pub position: Vector3<f64>,
    /// m/s.
    pub velocity: Vector3<f64>,
    /// rad/s.
    pub spin: Vector3<f64>,
}

/// A ball's velocity and spin as it leaves a surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rebound {
    /// m/s.
    pub velocity: Vector3<f64>,
    /// rad/s.
    pub spin: Vector3<f64>,
}

/// A ball on the strings, as one impulse (rigid-body impact with Coulomb friction,
/// Brach 1991; Cross, "Grip-slip behavior of a bouncing ball", 2002): the normal impulse
/// reverses the normal approach speed scaled by `restitution`; the tangential impulse
/// stops the surface's slip if friction can (the ball grips and leaves rolling), and is
/// μ times the normal impulse against the slip if it cannot. Its moment about the ball's
/// centre changes the spin. This is what rapier's contact solver does with one contact.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StringContact {
    /// Normal restitution e of ball on strings.
    pub restitution: f64,
    /// Coulomb friction μ of ball on strings.
    pub friction: f64,
    /// The ball's radius R, m.
    pub radius: f64,
    /// α of its moment of inertia α·m·R².
    pub inertia_factor: f64,
}

impl StringContact {
    /// `ball` on strings of `restitution` and `friction`.
    pub fn new(restitution: f64, friction: f64, ball: &BallProperties) -> Self {
        Self {
            restitution,
            friction,
            radius: ball.radius,
            inertia_factor: ball.inertia_factor,
        }
    }

    /// The ball arriving at `velocity` with `spin` on strings whose face normal is
    /// `normal` (either side) and whose contact point moves at `surface`.
    pub fn rebound(
        &self,
        normal: &Vector3<f64>,
        surface: &Vector3<f64>,
        velocity: &Vector3<f64>,
        spin: &Vector3<f64>,
    ) -> Rebound {
        let relative = velocity - surface;
        // n points from the strings to the ball: against the approach.
        let n = if normal.dot(&relative) <= 0.0 {
            *normal
        } else {
            -normal
        };
        let normal_impulse = -(1.0 + self.restitution) * n.dot(&relative);
        let tangential = self.tangential_impulse(&n, &relative, spin, normal_impulse);
        Rebound {
            velocity: velocity + n * normal_impulse + tangential,
            spin: spin + self.spin_change(&n, &tangential),
        }
    }

    /// The friction impulse per unit mass on a ball whose centre moves at `relative`
    /// against the strings and spins at `spin`, pressed by `normal_impulse` (per unit
    /// mass) along the unit `n`.
    pub fn tangential_impulse(
        &self,
        n: &Vector3<f64>,
        relative: &Vector3<f64>,
        spin: &Vector3<f64>,
        normal_impulse: f64,
    ) -> Vector3<f64> {
        // The ball's surface at the contact point, R from its centre along −n, slips at
        // u; an impulse j there changes u by j·(1 + 1/α): j = −u·α/(1 + α) stops it.
        let slip = relative - n * n.dot(relative) + spin.cross(&(-n * self.radius));
        let alpha = self.inertia_factor;
        let grip = slip * (alpha / (1.0 + alpha));
        let limit = self.friction * normal_impulse;
        if grip.norm() <= limit {
            -grip
        } else {
            -slip.normalize() * limit
        }
    }

    /// The spin an impulse `tangential` (per unit mass) at the contact point R along −n
    /// from the centre adds: (−R·n × j)/(α·R²).
    pub fn spin_change(&self, n: &Vector3<f64>, tangential: &Vector3<f64>) -> Vector3<f64> {
        -n.cross(tangential) / (self.inertia_factor * self.radius)
    }
}

/// The strike of `ball` on the racket at `pose` moving with `twist` ([v; ω] of the
/// head's origin, world frame), if the ball crosses the strung ellipse within `window` s
/// of that instant. Over so short a window the ball and the head move in straight lines;
/// the head's rotation enters the velocity of the contact point only.
pub fn strike(
    racket: &Racket,
    pose: &Isometry3<f64>,
    twist: &Vector6<f64>,
    ball: &Incoming,
    strings: &StringContact,
    window: f64,
) -> Option<Strike> {
    let head = pose.translation.vector;
    let normal = pose.rotation * Vector3::z();
    let (v_head, omega) = (twist.fixed_rows::<3>(0), twist.fixed_rows::<3>(3));
    let offset = ball.position - head;
    let closing = ball.velocity - v_head;
    let rate = normal.dot(&closing);
    if rate.abs() < 1e-9 {
        return None;
    }
    // n·(offset + closing·τ) = 0: the ball is in the strings' plane τ from now.
    let delay = -normal.dot(&offset) / rate;
    if delay.abs() > window {
        return None;
    }
    let relative = offset + closing * delay;
    let local = pose.rotation.inverse() * relative;
    if !racket.covers(&Point3::from(local)) {
        return None;
    }
    let point_velocity = v_head + omega.cross(&relative);
    let rebound = strings.rebound(&normal, &point_velocity, &ball.velocity, &ball.spin);
    Some(Strike {
        delay,
        point: head + v_head * delay + relative,
        velocity: rebound.velocity,
        spin: rebound.spin,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    fn racket() -> Racket {
        Racket {
            head_link: crate::robot::RACKET_HEAD.into(),
            semi_axes: (0.14, 0.11),
        }
    }

    /// Strings of restitution 0.8 and friction `friction` against a table-tennis ball.
    fn strings(friction: f64) -> StringContact {
        StringContact::new(0.8, friction, &BallProperties::TABLE_TENNIS)
    }

    fn ball(position: Vector3<f64>, velocity: Vector3<f64>) -> Incoming {
        Incoming {
            position,
            velocity,
            spin: Vector3::zeros(),
        }
    }

    /// Face normal along +x, the head at `at`.
    fn facing_plus_x(at: Vector3<f64>) -> Isometry3<f64> {
        let rotation = UnitQuaternion::rotation_between(&Vector3::z(), &Vector3::x()).unwrap();
        Isometry3::from_parts(Translation3::from(at), rotation)
    }

    #[test]
    fn a_still_racket_reflects_the_normal_velocity_scaled_by_the_restitution() {
        let pose = facing_plus_x(Vector3::new(0.6, 0.0, 1.0));
        let incoming = ball(
            Vector3::new(0.62, 0.05, 1.03),
            Vector3::new(-4.0, 0.5, -1.0),
        );
        let hit = strike(
            &racket(),
            &pose,
            &Vector6::zeros(),
            &incoming,
            &strings(0.0),
            0.02,
        )
        .expect("a hit");
        assert!((hit.delay - 0.005).abs() < 1e-12);
        assert!((hit.velocity - Vector3::new(3.2, 0.5, -1.0)).norm() < 1e-12);
        assert!((hit.point.x - 0.6).abs() < 1e-12);
        assert_eq!(
            hit.spin,
            Vector3::zeros(),
            "frictionless strings spin nothing"
        );
    }

    #[test]
    fn a_moving_racket_adds_its_velocity_and_momentum_conserves_in_its_frame() {
        // In the racket's frame the ball comes at −4 − 2 = −6 m/s and leaves at +4.8 m/s;
        // back in the world that is 4.8 + 2 = 6.8 m/s.
        let pose = facing_plus_x(Vector3::new(0.6, 0.0, 1.0));
        let twist = Vector6::new(2.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        let incoming = ball(Vector3::new(0.6, 0.0, 1.0), Vector3::new(-4.0, 0.0, 0.0));
        let hit = strike(&racket(), &pose, &twist, &incoming, &strings(0.3), 0.02).expect("a hit");
        assert!((hit.velocity.x - 6.8).abs() < 1e-12, "{}", hit.velocity);
    }

    /// The ball's angular momentum about the contact point, per unit mass: the impulse
    /// acts there, so the contact cannot change it.
    fn moment_about_contact(n: &Vector3<f64>, s: &StringContact, r: &Rebound) -> Vector3<f64> {
        (n * s.radius).cross(&r.velocity) + r.spin * (s.inertia_factor * s.radius.powi(2))
    }

    #[test]
    fn a_gripping_ball_leaves_rolling_and_keeps_its_moment_about_the_contact() {
        let strings = strings(0.3);
        let n = Vector3::x();
        let before = Rebound {
            velocity: Vector3::new(-5.0, 0.3, -1.0),
            spin: Vector3::new(10.0, -80.0, 20.0),
        };
        let after = strings.rebound(&n, &Vector3::zeros(), &before.velocity, &before.spin);
        // Gripped (friction could have done more): the surface leaves without slipping.
        let slip =
            after.velocity - n * n.dot(&after.velocity) + after.spin.cross(&(-n * strings.radius));
        assert!(slip.norm() < 1e-12, "slip {slip}");
        let lost = moment_about_contact(&n, &strings, &before)
            - moment_about_contact(&n, &strings, &after);
        assert!(lost.norm() < 1e-12, "{lost}");
        assert!((after.velocity.x - 4.0).abs() < 1e-12);
    }

    #[test]
    fn a_sliding_ball_takes_mu_times_the_normal_impulse_against_its_slip() {
        // 40 m/s across a 1 m/s approach: friction cannot stop the slip.
        let strings = strings(0.3);
        let n = Vector3::x();
        let velocity = Vector3::new(-1.0, 40.0, 0.0);
        let after = strings.rebound(&n, &Vector3::zeros(), &velocity, &Vector3::zeros());
        let normal_impulse = 1.8;
        let change = after.velocity - velocity;
        assert!((change.x - normal_impulse).abs() < 1e-12);
        assert!((change.y + 0.3 * normal_impulse).abs() < 1e-12, "{change}");
        assert!(change.z.abs() < 1e-12);
        assert!(
            moment_about_contact(
                &n,
                &strings,
                &Rebound {
                    velocity,
                    spin: Vector3::zeros()
                }
            )
            .metric_distance(&moment_about_contact(&n, &strings, &after))
                < 1e-12
        );
    }

    #[test]
    fn topspin_leaves_a_still_racket_upward_and_backspin_downward() {
        // Flying −x toward strings facing +x; topspin turns its front face downward.
        let strings = strings(0.3);
        let velocity = Vector3::new(-5.0, 0.0, 0.0);
        let spun = |spin_y: f64| {
            let spin = Vector3::new(0.0, spin_y, 0.0);
            let topspin = spin.cross(&velocity).z < 0.0;
            let after = strings.rebound(&Vector3::x(), &Vector3::zeros(), &velocity, &spin);
            (topspin, after.velocity.z)
        };
        let (topspin, up) = spun(-150.0);
        assert!(topspin && up > 0.5, "{up}");
        let (topspin, down) = spun(150.0);
        assert!(!topspin && down < -0.5, "{down}");
    }

    #[test]
    fn balls_outside_the_ellipse_or_the_window_are_missed() {
        let pose = facing_plus_x(Vector3::new(0.6, 0.0, 1.0));
        let v = Vector3::new(-4.0, 0.0, 0.0);
        let r = racket();
        let at = |y: f64, z: f64, x: f64| {
            let incoming = ball(Vector3::new(x, y, z), v);
            strike(&r, &pose, &Vector6::zeros(), &incoming, &strings(0.3), 0.02)
        };
        // The head's x axis is world −z here (z rotated onto x), so world z spans the
        // 0.14 m semi-axis and world y the 0.11 m one.
        assert!(at(0.10, 1.0, 0.6).is_some());
        assert!(at(0.12, 1.0, 0.6).is_none());
        assert!(at(0.0, 1.13, 0.6).is_some());
        assert!(at(0.0, 1.15, 0.6).is_none());
        assert!(
            at(0.0, 1.0, 0.6 + 4.0 * 0.021).is_none(),
            "outside the window"
        );
    }
}
