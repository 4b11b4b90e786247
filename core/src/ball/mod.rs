//! Ball flight: properties of the balls, the drag flight model, plane crossings, throws.

pub mod crossing;
pub mod flight;
pub mod properties;
pub mod throw;

pub use crossing::{Crossing, CrossingPlane, CrossingPrediction, Integration};
pub use flight::{BallState, FlightModel, Matrix7, Vector7};
pub use properties::{BallKind, BallProperties, STANDARD_GRAVITY};
pub use throw::{Throw, ThrowDistribution};
