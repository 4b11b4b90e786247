use nalgebra::Vector3;

/// One tracked ball position: where the tracker saw the ball, and when the camera
/// captured it (seconds on the clock the whole system shares).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Observation {
    pub t: f64,
    pub position: Vector3<f64>,
}

impl Observation {
    pub fn new(t: f64, position: Vector3<f64>) -> Self {
        Self { t, position }
    }

    pub fn is_finite(&self) -> bool {
        self.t.is_finite() && self.position.iter().all(|c| c.is_finite())
    }
}
