//! Movement primitives: ProMPs learnt from demonstrations and conditioned on a hitting
//! via point, hitting DMPs, and the synthetic demonstrations the WAM learns from.

mod basis;
mod blend;
mod conditioning;
mod demonstration;
mod dmp;
mod handover;
mod promp;
mod synthetic;

pub use basis::{BasisValues, GaussianBasis};
pub use blend::{StartBlend, dsmoothstep, smoothstep};
pub use conditioning::ViaPointConditioner;
pub use demonstration::{Demonstration, DemonstrationError, check_consistent};
pub use dmp::{HittingDmp, Rollout};
pub use handover::Handover;
pub use promp::{FitOptions, JointRange, ProMp, ProMpError, StateDistribution, Trajectory};
pub use synthetic::{
    HitState, StrokeOptions, SyntheticError, SyntheticStroke, Unreachable, strokes_through,
};
