//! Where a ball meets the moving racket and how it leaves: the kinematic contact model of
//! the learner's fast evaluation. The racket is a rigid ellipse moving with the head's
//! twist; the ball a point. The normal component of the relative velocity reverses,
//! scaled by the restitution; the tangential one is kept (frictionless strings).

use nalgebra::{Isometry3, Point3, Vector3, Vector6};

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
}

/// The strike of a ball at `ball` with velocity `ball_velocity` on the racket at `pose`
/// moving with `twist` ([v; ω] of the head's origin, world frame), if the ball crosses
/// the strung ellipse within `window` s of that instant. Over so short a window the ball
/// and the head move in straight lines; the head's rotation enters the velocity of the
/// contact point only.
pub fn strike(
    racket: &Racket,
    pose: &Isometry3<f64>,
    twist: &Vector6<f64>,
    ball: &Vector3<f64>,
    ball_velocity: &Vector3<f64>,
    restitution: f64,
    window: f64,
) -> Option<Strike> {
    let head = pose.translation.vector;
    let normal = pose.rotation * Vector3::z();
    let (v_head, omega) = (twist.fixed_rows::<3>(0), twist.fixed_rows::<3>(3));
    let offset = ball - head;
    let closing = ball_velocity - v_head;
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
    let point = head + v_head * delay + relative;
    let point_velocity = v_head + omega.cross(&relative);
    let incoming = ball_velocity - point_velocity;
    let normal_speed = normal.dot(&incoming);
    let outgoing = incoming - (1.0 + restitution) * normal_speed * normal;
    Some(Strike {
        delay,
        point,
        velocity: point_velocity + outgoing,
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

    /// Face normal along +x, the head at `at`.
    fn facing_plus_x(at: Vector3<f64>) -> Isometry3<f64> {
        let rotation = UnitQuaternion::rotation_between(&Vector3::z(), &Vector3::x()).unwrap();
        Isometry3::from_parts(Translation3::from(at), rotation)
    }

    #[test]
    fn a_still_racket_reflects_the_normal_velocity_scaled_by_the_restitution() {
        let pose = facing_plus_x(Vector3::new(0.6, 0.0, 1.0));
        let ball = Vector3::new(0.62, 0.05, 1.03);
        let velocity = Vector3::new(-4.0, 0.5, -1.0);
        let hit = strike(
            &racket(),
            &pose,
            &Vector6::zeros(),
            &ball,
            &velocity,
            0.8,
            0.02,
        )
        .expect("a hit");
        assert!((hit.delay - 0.005).abs() < 1e-12);
        assert!((hit.velocity - Vector3::new(3.2, 0.5, -1.0)).norm() < 1e-12);
        assert!((hit.point.x - 0.6).abs() < 1e-12);
    }

    #[test]
    fn a_moving_racket_adds_its_velocity_and_momentum_conserves_in_its_frame() {
        // In the racket's frame the ball comes at −4 − 2 = −6 m/s and leaves at +4.8 m/s;
        // back in the world that is 4.8 + 2 = 6.8 m/s.
        let pose = facing_plus_x(Vector3::new(0.6, 0.0, 1.0));
        let twist = Vector6::new(2.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        let ball = Vector3::new(0.6, 0.0, 1.0);
        let hit = strike(
            &racket(),
            &pose,
            &twist,
            &ball,
            &Vector3::new(-4.0, 0.0, 0.0),
            0.8,
            0.02,
        )
        .expect("a hit");
        assert!((hit.velocity.x - 6.8).abs() < 1e-12, "{}", hit.velocity);
    }

    #[test]
    fn balls_outside_the_ellipse_or_the_window_are_missed() {
        let pose = facing_plus_x(Vector3::new(0.6, 0.0, 1.0));
        let v = Vector3::new(-4.0, 0.0, 0.0);
        let r = racket();
        let at = |y: f64, z: f64, x: f64| {
            strike(
                &r,
                &pose,
                &Vector6::zeros(),
                &Vector3::new(x, y, z),
                &v,
                0.8,
                0.02,
            )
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
