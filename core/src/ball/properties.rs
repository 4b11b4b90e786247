//! Physical properties of the balls rally tracks.

use serde::{Deserialize, Serialize};

/// Standard gravity, m/s². The world frame has +z up.
pub const STANDARD_GRAVITY: f64 = 9.80665;

/// The kinds of ball with a preset, named as in config files.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BallKind {
    /// A 40 mm, 2.7 g table-tennis ball.
    TableTennis,
    /// A badminton shuttlecock (its drag is much larger: terminal speed ≈ 7 m/s).
    Shuttlecock,
}

/// A table-tennis ball's Magnus coefficient ρ·A·r·c/(2m) = 0.0022, with ρ = 1.2 kg/m³,
/// A = πr², r = 20 mm, m = 2.7 g and the lift slope c = C_L/S ≈ 0.39: fitted to the
/// spin-measured tracks rally's checks hold (docs/estimation.md says how, and where the
/// linear lift stops holding).
pub const TABLE_TENNIS_MAGNUS: f64 = 0.0022;

/// Mass, size and drag of one ball.
///
/// `drag` is the thesis's k = k_D / m (eq. 5.12) in 1/m: the drag deceleration is
/// k·|v|·v.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BallProperties {
    /// kg
    pub mass: f64,
    /// m
    pub radius: f64,
    /// 1/m
    pub drag: f64,
    /// The Magnus coefficient c of the flight's lift c·(ω × v), dimensionless
    /// ([`FlightModel`](super::FlightModel) says the model).
    pub magnus: f64,
    /// α of its moment of inertia α·m·R² about a diameter, which sets how much spin a
    /// contact's friction gives it and takes.
    pub inertia_factor: f64,
}

/// α of a thin spherical shell, I = ⅔·m·R²: a table-tennis ball (0.4 mm of celluloid or
/// plastic on a 20 mm radius) within 2 %.
pub const THIN_SHELL: f64 = 2.0 / 3.0;

impl BallProperties {
    /// A 40 mm, 2.7 g table-tennis ball; k ≈ 0.11 1/m (ρ·C_D·A / 2m with C_D ≈ 0.4).
    pub const TABLE_TENNIS: Self = Self {
        mass: 0.0027,
        radius: 0.020,
        drag: 0.11,
        magnus: TABLE_TENNIS_MAGNUS,
        inertia_factor: THIN_SHELL,
    };

    /// A feather shuttlecock of 5.1 g (4.74–5.50 g allowed), skirt 68 mm across;
    /// k = g / v_t² with terminal speed v_t ≈ 6.8 m/s.
    pub const SHUTTLECOCK: Self = Self {
        mass: 0.0051,
        radius: 0.034,
        drag: 0.21,
        magnus: 0.0,
        // Its mass sits in the cork, near the contact; its spin does not lift and is
        // taken as a shell's, which only the strings' friction sees.
        inertia_factor: THIN_SHELL,
    };

    /// The preset of `kind`.
    pub fn of(kind: BallKind) -> Self {
        match kind {
            BallKind::TableTennis => Self::TABLE_TENNIS,
            BallKind::Shuttlecock => Self::SHUTTLECOCK,
        }
    }

    /// The speed at which drag balances gravity, √(g / k).
    pub fn terminal_speed(&self, gravity: f64) -> f64 {
        (gravity / self.drag).sqrt()
    }
}
