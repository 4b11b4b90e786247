use nalgebra::Vector3;

/// One tracked ball position: where the tracker saw the ball, and when the camera
/// captured it (seconds on the clock the whole system shares).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Observation {
    /// When the ball was there, s.
    pub t: f64,
    /// Where, m.
    pub position: Vector3<f64>,
}

impl Observation {
    /// An observation of `position` at `t`.
    pub fn new(t: f64, position: Vector3<f64>) -> Self {
        Self { t, position }
    }

    /// Whether the time and every coordinate are finite.
    pub fn is_finite(&self) -> bool {
        self.t.is_finite() && self.position.iter().all(|c| c.is_finite())
    }
}
