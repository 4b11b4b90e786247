//! Demonstrations that aim returns: the contact-aware prior's racket states for a sample
//! of the launcher's throws, each aimed at a target in a rectangle of the opponent's
//! half, made into strokes (`movement::strokes_through`). Their ProMP spans the face
//! tilts and speeds a return anywhere in the rectangle needs, so θ's ±`WIDTH` σ reaches
//! them.

use nalgebra::Point3;

use super::prior::{ContactPrior, RacketState};
use crate::ball::ThrowDistribution;
use crate::movement::{
    Demonstration, FitOptions, HitState, ProMp, StrokeOptions, SyntheticError, SyntheticStroke,
    Unreachable, strokes_through,
};
use crate::robot::HittingArea;

/// How many aimed strokes the shipped ProMP is fitted to, and over which targets.
pub const AIMED_COUNT: usize = 49;

/// The targets the shipped demonstrations aim at, [x₀, y₀, x₁, y₁]: the centre of the
/// opponent's half ± 1.5 m, wider than the 2 m × 2 m a return is asked for.
pub fn aimed_targets(prior: &ContactPrior) -> [f64; 4] {
    let [x, y] = prior.court.centre();
    [x - 1.5, y - 1.5, x + 1.5, y + 1.5]
}

/// `count` strokes returning throws of `throws` to targets drawn in `targets`, and the
/// racket state each was made for.
pub fn aimed_strokes(
    prior: &ContactPrior,
    throws: &ThrowDistribution,
    targets: [f64; 4],
    count: usize,
    options: &StrokeOptions,
) -> Result<(Vec<SyntheticStroke>, Vec<RacketState>), Unreachable> {
    let states = prior.racket_states(throws, targets, count, options.seed);
    let hits: Vec<HitState> = states
        .iter()
        .map(|r| HitState {
            point: Point3::from(r.position - prior.mount),
            normal: r.normal,
            velocity: r.velocity,
        })
        .collect();
    let area = HittingArea::wam();
    let strokes = strokes_through(&prior.arm, &prior.head, &area, &hits, options)?;
    Ok((strokes, states))
}

/// The ProMP of the default aimed strokes on the prior's arm (what `rally promp demos`
/// and `rally promp fit` write to config/promp.json, hit phase aside).
pub fn aimed_promp(
    prior: &ContactPrior,
    throws: &ThrowDistribution,
) -> Result<ProMp, SyntheticError> {
    let options = StrokeOptions::default();
    let (strokes, _) = aimed_strokes(prior, throws, aimed_targets(prior), AIMED_COUNT, &options)?;
    let demos: Vec<Demonstration> = strokes.into_iter().map(|s| s.demonstration).collect();
    Ok(ProMp::fit(
        &demos,
        prior.arm.joint_ranges(),
        &FitOptions::default(),
    )?)
}
