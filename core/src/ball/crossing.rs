//! Where and when a ball crosses a plane — the hitting plane x = plane_x, travelling in
//! −x, or the floor, falling in −z — with the covariance of that prediction propagated
//! through the flight.

use nalgebra::{SMatrix, Vector3};

use super::flight::{FlightModel, Matrix7, Vector7};

/// An axis-aligned plane, crossed when the coordinate `axis` falls through `level`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CrossingPlane {
    /// The coordinate: 0 for x, 1 for y, 2 for z.
    pub axis: usize,
    /// The plane's value of that coordinate, m.
    pub level: f64,
}

impl CrossingPlane {
    /// The hitting plane x = `x`, for a ball travelling in −x.
    pub fn hitting(x: f64) -> Self {
        Self { axis: 0, level: x }
    }

    /// The horizontal plane z = `z` (the floor, or the ball centre one radius above it).
    pub fn floor(z: f64) -> Self {
        Self { axis: 2, level: z }
    }

    fn height(&self, x: &Vector7) -> f64 {
        x[self.axis] - self.level
    }

    fn rate(&self, x: &Vector7) -> f64 {
        x[3 + self.axis]
    }
}

/// How finely and how far ahead to integrate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Integration {
    /// RK4 step, s. The flight's time constant is seconds, so 10 ms is exact to ~1e-9 m.
    pub step: f64,
    /// Give up when the crossing lies further ahead than this, s.
    pub horizon: f64,
}

/// Covariance of a crossing, over [t, p (3), v (3)] at the crossing. The crossed axis's
/// position row and column are zero: the crossing fixes that coordinate.
pub type CrossingCovariance = SMatrix<f64, 7, 7>;

/// A predicted crossing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Crossing {
    /// Time of the crossing, on the clock of the state it was predicted from, s.
    pub time: f64,
    /// Where the ball crosses, m.
    pub position: Vector3<f64>,
    /// Its velocity there, m/s.
    pub velocity: Vector3<f64>,
    /// The spin it flew with, rad/s (zero from a flight without spin).
    pub spin: Vector3<f64>,
}

/// A predicted crossing with its uncertainty.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CrossingPrediction {
    /// The crossing from the estimate's mean.
    pub crossing: Crossing,
    /// Its uncertainty, the estimate's covariance carried to the crossing.
    pub covariance: CrossingCovariance,
}

impl CrossingPrediction {
    /// The standard deviation of the crossing point in a plane of constant x: the larger
    /// of y's and z's.
    pub fn plane_sigma(&self) -> f64 {
        self.covariance[(2, 2)].max(self.covariance[(3, 3)]).sqrt()
    }
}

/// The crossing of `plane` by a ball in state `x` at time `t`, without uncertainty.
pub fn predict_crossing(
    model: &FlightModel,
    t: f64,
    x: &Vector7,
    plane: CrossingPlane,
    integration: Integration,
) -> Option<Crossing> {
    let (offset, state) = integrate_to_plane(model, x, plane, integration, |_, _| {})?;
    Some(crossing_at(model, t + offset, &state))
}

/// The crossing of `plane` by a ball in state `x` with covariance `p` at time `t`. The
/// covariance is propagated with the flight's transition matrices and the continuous-time
/// process noise density `process_noise` (covariance per second).
pub fn predict_crossing_with_covariance(
    model: &FlightModel,
    t: f64,
    x: &Vector7,
    p: &Matrix7,
    process_noise: &Matrix7,
    plane: CrossingPlane,
    integration: Integration,
) -> Option<CrossingPrediction> {
    let mut covariance = *p;
    let (offset, state) = integrate_to_plane(model, x, plane, integration, |phi, dt| {
        covariance = phi * covariance * phi.transpose() + process_noise * dt;
    })?;
    // The state covariance at the crossing's (random) time maps to the crossing's by
    // δt = −δp_a / v_a, δp = δp + v·δt, δv = δv + a·δt.
    let velocity = state.fixed_rows::<3>(3).into_owned();
    let acceleration = model.acceleration(&velocity, state[super::flight::DRAG]);
    let mut dt_row = SMatrix::<f64, 1, 7>::zeros();
    dt_row[plane.axis] = -1.0 / plane.rate(&state);
    let mut jacobian = SMatrix::<f64, 7, 7>::zeros();
    jacobian.set_row(0, &dt_row);
    for i in 0..3 {
        jacobian[(1 + i, i)] = 1.0;
        jacobian[(4 + i, 3 + i)] = 1.0;
        jacobian.set_row(1 + i, &(jacobian.row(1 + i) + velocity[i] * dt_row));
        jacobian.set_row(4 + i, &(jacobian.row(4 + i) + acceleration[i] * dt_row));
    }
    let covariance = jacobian * covariance * jacobian.transpose();
    Some(CrossingPrediction {
        crossing: crossing_at(model, t + offset, &state),
        covariance: 0.5 * (covariance + covariance.transpose()),
    })
}

fn crossing_at(model: &FlightModel, time: f64, x: &Vector7) -> Crossing {
    Crossing {
        time,
        position: x.fixed_rows::<3>(0).into(),
        velocity: x.fixed_rows::<3>(3).into(),
        spin: model.spin,
    }
}

/// Steps the flight until it falls through `plane`, calling `on_step(Φ, dt)` for every
/// step taken (the last one ends exactly on the plane). Returns the time offset and the
/// state on the plane, or None when the ball is already past it, moves away from it for
/// good, or does not reach it within the horizon.
fn integrate_to_plane(
    model: &FlightModel,
    x: &Vector7,
    plane: CrossingPlane,
    integration: Integration,
    mut on_step: impl FnMut(&Matrix7, f64),
) -> Option<(f64, Vector7)> {
    if plane.height(x) < 0.0 {
        return None;
    }
    // Along x, drag slows the ball but never turns it: moving away means never arriving.
    if plane.axis != 2 && plane.rate(x) >= 0.0 {
        return None;
    }
    let mut state = *x;
    let mut elapsed = 0.0;
    while elapsed < integration.horizon {
        let (next, phi) = model.step_with_transition(&state, integration.step);
        if plane.height(&next) > 0.0 {
            on_step(&phi, integration.step);
            state = next;
            elapsed += integration.step;
            continue;
        }
        // The plane lies inside this step: Newton on the sub-step length, starting from
        // the linear guess. One RK4 sub-step is as exact as the full steps.
        let mut tau = (plane.height(&state) / -plane.rate(&state)).clamp(0.0, integration.step);
        for _ in 0..4 {
            let at = model.step(&state, tau);
            tau = (tau - plane.height(&at) / plane.rate(&at)).clamp(0.0, integration.step);
        }
        let (on_plane, phi) = model.step_with_transition(&state, tau);
        on_step(&phi, tau);
        return Some((elapsed + tau, on_plane));
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    const INTEGRATION: Integration = Integration {
        step: 0.01,
        horizon: 5.0,
    };

    #[test]
    fn drag_free_crossing_matches_the_parabola() {
        let model = FlightModel::new(9.81);
        let x = Vector7::from([3.0, 0.1, 1.0, -4.0, 0.2, 2.0, 0.0]);
        let c = predict_crossing(&model, 1.0, &x, CrossingPlane::hitting(0.0), INTEGRATION)
            .expect("crosses");
        let t = 3.0 / 4.0;
        assert!((c.time - (1.0 + t)).abs() < 1e-12);
        assert!((c.position.y - (0.1 + 0.2 * t)).abs() < 1e-12);
        assert!((c.position.z - (1.0 + 2.0 * t - 0.5 * 9.81 * t * t)).abs() < 1e-12);
        assert!((c.velocity.z - (2.0 - 9.81 * t)).abs() < 1e-12);
    }

    #[test]
    fn landing_of_a_drop_matches_free_fall() {
        let model = FlightModel::new(9.81);
        let x = Vector7::from([0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0]);
        let c = predict_crossing(&model, 0.0, &x, CrossingPlane::floor(0.0), INTEGRATION)
            .expect("lands");
        assert!((c.time - (2.0 * 2.0 / 9.81_f64).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn moving_away_never_crosses() {
        let model = FlightModel::new(9.81);
        let x = Vector7::from([3.0, 0.0, 1.0, 1.0, 0.0, 2.0, 0.1]);
        let plane = CrossingPlane::hitting(0.0);
        assert!(predict_crossing(&model, 0.0, &x, plane, INTEGRATION).is_none());
    }

    #[test]
    fn crossing_covariance_matches_finite_differences_of_the_crossing() {
        // With no process noise, the crossing covariance is J P Jᵀ with J the derivative
        // of the crossing [t, p, v] with respect to the start state; check J by central
        // differences of the crossing itself.
        let model = FlightModel::new(9.81);
        let plane = CrossingPlane::hitting(0.0);
        let x = Vector7::from([3.2, -0.1, 1.1, -4.5, 0.3, 2.5, 0.12]);
        let crossing_vector = |x: &Vector7| {
            let c = predict_crossing(&model, 0.0, x, plane, INTEGRATION).expect("crosses");
            SMatrix::<f64, 7, 1>::from([
                c.time,
                c.position.x,
                c.position.y,
                c.position.z,
                c.velocity.x,
                c.velocity.y,
                c.velocity.z,
            ])
        };
        let mut jacobian = SMatrix::<f64, 7, 7>::zeros();
        for j in 0..7 {
            let h = 1e-6;
            let mut plus = x;
            plus[j] += h;
            let mut minus = x;
            minus[j] -= h;
            jacobian.set_column(
                j,
                &((crossing_vector(&plus) - crossing_vector(&minus)) / (2.0 * h)),
            );
        }
        let p = Matrix7::from_diagonal(&Vector7::from([1e-4, 2e-4, 3e-4, 1e-2, 2e-2, 3e-2, 1e-3]));
        let predicted = predict_crossing_with_covariance(
            &model,
            0.0,
            &x,
            &p,
            &Matrix7::zeros(),
            plane,
            INTEGRATION,
        )
        .expect("crosses");
        let expected = jacobian * p * jacobian.transpose();
        let error = (predicted.covariance - expected).abs().max();
        assert!(error < 1e-6 * expected.abs().max(), "error {error}");
    }
}
