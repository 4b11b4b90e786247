//! The court (config/sim.toml's `[court]`): a net across the room at x = `net_x` and the
//! opponent's half beyond it, a rectangle on the floor. The robot stands on the near side
//! (x < `net_x`), the launcher on the far side. A struck ball is *returned* when it
//! clears the net and first lands inside the opponent's half — what every table-tennis
//! and badminton robot is scored by, and what the hitting task's cost asks for.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::ball::{BallState, FlightModel};
use crate::check::{self, Checked, Invalid, Validate};

/// The net and the opponent's half (`[court]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Court {
    /// The net's line, x = net_x, m.
    pub net_x: f64,
    /// The top of the net above the floor, m (1.55 m at a badminton net's posts).
    pub net_height: f64,
    /// The net's width along y, centred on y = 0, m (between the posts: 6.1 m).
    pub net_width: f64,
    /// The opponent's half along x, m: from the net to its back line.
    pub opponent_x: [f64; 2],
    /// The opponent's half along y, m.
    pub opponent_y: [f64; 2],
}

impl Default for Court {
    /// A badminton singles half-court (6.7 m deep, 5.18 m wide) behind a 1.55 m net 2 m
    /// in front of the robot's base.
    fn default() -> Self {
        Self {
            net_x: 2.0,
            net_height: 1.55,
            net_width: 6.1,
            opponent_x: [2.0, 8.7],
            opponent_y: [-2.59, 2.59],
        }
    }
}

impl Validate for Court {
    fn validate(&self) -> Checked {
        check::within("net_x", self.net_x, -50.0..=50.0, "m")?;
        check::within("net_height", self.net_height, 0.0..=10.0, "m")?;
        check::within("net_width", self.net_width, 0.0..=50.0, "m")?;
        check::ordered("opponent_x", self.opponent_x, -50.0..=50.0, "m")?;
        check::ordered("opponent_y", self.opponent_y, -50.0..=50.0, "m")?;
        if self.opponent_x[0] < self.net_x {
            return Err(Invalid::new(
                "opponent_x",
                format!("{:?}", self.opponent_x),
                format!("must lie beyond the net (x ≥ net_x = {} m)", self.net_x),
            ));
        }
        Ok(())
    }
}

/// How a struck ball's flight ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Fate {
    /// Over the net, first landing inside the opponent's half.
    In,
    /// Over (or around) the net, first landing outside the opponent's half.
    Out,
    /// Into the net.
    Net,
    /// Down on the robot's own side without reaching the net.
    Short,
}

/// A struck ball's flight, judged.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Judged {
    /// How the flight ended.
    pub fate: Fate,
    /// Where it first reached the floor (its centre one radius above it); None in the net.
    pub landing: Option<Vector3<f64>>,
    /// How far the ball's underside passed above the net's top, m (negative: into the
    /// net; NaN when it never reached the net's line).
    pub clearance: f64,
}

impl Judged {
    /// Whether the ball cleared the net and landed in the opponent's half.
    pub fn returned(&self) -> bool {
        self.fate == Fate::In
    }
}

/// The integration step of a judged flight, s: RK4 at 5 ms is well under a millimetre
/// off over the few seconds of a return.
const STEP: f64 = 0.005;

/// A return that has not landed after this long is judged where it is, s.
const HORIZON: f64 = 10.0;

impl Court {
    /// Whether a point on the floor lies inside the opponent's half.
    pub fn is_in(&self, x: f64, y: f64) -> bool {
        let ([x0, x1], [y0, y1]) = (self.opponent_x, self.opponent_y);
        (x0..=x1).contains(&x) && (y0..=y1).contains(&y)
    }

    /// The centre of the opponent's half.
    pub fn centre(&self) -> [f64; 2] {
        let ([x0, x1], [y0, y1]) = (self.opponent_x, self.opponent_y);
        [0.5 * (x0 + x1), 0.5 * (y0 + y1)]
    }

    /// Flies a ball of `radius` from `state` under `flight` until it reaches the floor
    /// or the net, and judges it.
    pub fn judge(&self, flight: &FlightModel, state: &BallState, radius: f64) -> Judged {
        let traced = self.trace(flight, state, radius);
        let fate = match traced.landing {
            _ if traced.clearance < 0.0
                && 2.0 * traced.net_y.abs() <= self.net_width + 2.0 * radius =>
            {
                Fate::Net
            }
            Some(l) if l.x < self.net_x => Fate::Short,
            Some(l) if self.is_in(l.x, l.y) => Fate::In,
            None if traced.clearance.is_nan() => Fate::Short,
            _ => Fate::Out,
        };
        Judged {
            fate,
            landing: traced.landing.filter(|_| fate != Fate::Net),
            clearance: traced.clearance,
        }
    }

    /// Flies a ball as [`Court::judge`] does, through the net as if it were not there:
    /// where it lands and how far it passed over the net's top.
    pub fn trace(&self, flight: &FlightModel, state: &BallState, radius: f64) -> Traced {
        let mut x = state.to_vector();
        let (mut clearance, mut net_y) = (f64::NAN, f64::NAN);
        let mut t = 0.0;
        while t < HORIZON {
            let next = flight.step(&x, STEP);
            t += STEP;
            let (before, after) = (x[0] - self.net_x, next[0] - self.net_x);
            if clearance.is_nan() && before < 0.0 && after >= 0.0 {
                let s = before / (before - after);
                net_y = x[1] + s * (next[1] - x[1]);
                clearance = x[2] + s * (next[2] - x[2]) - radius - self.net_height;
            }
            if next[2] <= radius && next[5] < 0.0 {
                let s = (x[2] - radius) / (x[2] - next[2]);
                let landing = Vector3::new(
                    x[0] + s * (next[0] - x[0]),
                    x[1] + s * (next[1] - x[1]),
                    radius,
                );
                return Traced {
                    landing: Some(landing),
                    clearance,
                    net_y,
                };
            }
            x = next;
        }
        Traced {
            landing: None,
            clearance,
            net_y,
        }
    }
}

/// A flight traced through the net.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Traced {
    /// Where the traced flight first reached the floor, if it did within the trace.
    pub landing: Option<Vector3<f64>>,
    /// As [`Judged::clearance`].
    pub clearance: f64,
    /// Where it crossed the net's line along y, m (NaN: it never did).
    pub net_y: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// In vacuum a ball from height h at speed (u, 0, w) reaches the net's line at
    /// t = d/u, z = h + w·t − g·t²/2, and the floor where h + w·t − g·t²/2 = r.
    #[test]
    fn a_ball_in_vacuum_lands_where_the_parabola_says() {
        let court = Court::default();
        let flight = FlightModel::new(9.81);
        let (h, u, w, r) = (1.1, 6.0, 4.0, 0.02);
        let judged = court.judge(
            &flight,
            &BallState::new(Vector3::new(0.6, 0.3, h), Vector3::new(u, 0.0, w), 0.0),
            r,
        );
        let t_net = (court.net_x - 0.6) / u;
        let z_net = h + w * t_net - 0.5 * 9.81 * t_net * t_net;
        assert!((judged.clearance - (z_net - r - court.net_height)).abs() < 1e-3);
        // h − r + w t − g t²/2 = 0
        let t_land = (w + (w * w + 2.0 * 9.81 * (h - r)).sqrt()) / 9.81;
        let landing = judged.landing.expect("a landing");
        assert!((landing.x - (0.6 + u * t_land)).abs() < 1e-3, "{landing}");
        assert!((landing.y - 0.3).abs() < 1e-9);
        assert_eq!(judged.fate, Fate::In);
        assert!(judged.returned());
    }

    #[test]
    fn into_the_net_short_and_long_are_told_apart() {
        let court = Court::default();
        let flight = FlightModel::new(9.81);
        let judge = |v: [f64; 3]| {
            let state = BallState::new(Vector3::new(0.6, 0.0, 1.1), Vector3::from(v), 0.0);
            court.judge(&flight, &state, 0.02)
        };
        let net = judge([6.0, 0.0, 0.0]);
        assert_eq!(net.fate, Fate::Net);
        assert!(net.clearance < 0.0 && net.landing.is_none());
        let short = judge([1.0, 0.0, 0.0]);
        assert_eq!(short.fate, Fate::Short);
        assert!(short.clearance.is_nan());
        let long = judge([12.0, 0.0, 7.0]);
        assert_eq!(long.fate, Fate::Out);
        assert!(long.landing.is_some_and(|l| l.x > court.opponent_x[1]));
        let wide = judge([6.0, 4.0, 4.0]);
        assert_eq!(wide.fate, Fate::Out, "{wide:?}");
    }

    #[test]
    fn a_court_with_its_half_before_the_net_is_refused() {
        let court = Court {
            opponent_x: [1.0, 8.0],
            ..Court::default()
        };
        let refused = court.validate().unwrap_err();
        assert_eq!(refused.key, "opponent_x");
        assert!(Court::default().validate().is_ok());
    }
}
