//! The tracker feed.

use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// tracker feed → rallyd: one ball observation, 120 Hz.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("rally::v1::BallObservation")]
#[repr(C)]
pub struct BallObservation {
    /// Strictly increasing, one per observation.
    pub sequence: u64,
    /// When the camera saw it (mid-exposure, not when it was published), on the
    /// backend's clock.
    pub timestamp_ns: u64,
    /// World frame, m.
    #[serde(with = "super::nan::array")]
    pub position: [f64; 3],
}
