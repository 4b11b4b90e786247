//! The contact-aware prior as a policy: its strokes planned for many states of the task
//! and fitted on random Fourier features of the state, as `rally learn --algo model`
//! ships it and the online calibration re-plans it.

use nalgebra::{DMatrix, DVector};
use rally_core::hitting::{CONTEXT_DIM, HittingTask, STATE_RESOLUTION};
use rally_core::policy::{Features, GaussianPolicy, RandomFourierFeatures, mean_pairwise_distance};
use rally_core::policy_search::Task;
use rand::SeedableRng;
use rand::rngs::SmallRng;
use rayon::prelude::*;
use serde::Serialize;

use crate::config::LearnConfig;
use crate::evaluation::mean_strokes;

/// Every dimension of the state at its own spread: what a learner starting from nothing
/// knows of how the stroke varies.
pub const ISOTROPIC: [f64; CONTEXT_DIM] = [1.0; CONTEXT_DIM];

/// How quickly the contact-aware prior's stroke changes along each dimension of the
/// state, in units of that dimension's spread: the posture at the hit follows where the
/// ball crosses the plane (y and z at a fifth and three tenths of their spread) and
/// barely how fast it comes (its velocity at two to three spreads). Found by a
/// coordinate search on held-out plans; on 1024 features it lands the fitted prior a
/// median 3.9 cm from τ_des in the model's world against 7.5 cm with every dimension at
/// its spread (docs/results/learning.md).
pub const PRIOR_LENGTH_SCALES: [f64; CONTEXT_DIM] =
    [1.0, 0.2, 0.3, 3.0, 2.0, 3.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0];

/// θ = 0 (the ProMP's mean at the hit) in every state, exploration `sigma`, on `count`
/// RFFs of the standardised state (each dimension scaled by its spread over sampled
/// states, so that T's tenth of a second counts as much as a metre of target, times its
/// `length_scales` entry) with the thesis's bandwidth rule in those units: the mean
/// pairwise distance of the states.
pub fn initial_policy(
    task: &HittingTask,
    count: usize,
    sigma: f64,
    seed: u64,
    length_scales: &[f64; CONTEXT_DIM],
) -> GaussianPolicy {
    let mut rng = SmallRng::seed_from_u64(0xFEA7 ^ seed);
    let dim = task.context_dim();
    let states: Vec<DVector<f64>> = (0..200)
        .map(|_| {
            let mut s = DVector::zeros(dim);
            task.sample_context(&mut rng, s.as_mut_slice());
            s
        })
        .collect();
    let n = states.len() as f64;
    let mean: Vec<f64> = (0..dim)
        .map(|j| states.iter().map(|s| s[j]).sum::<f64>() / n)
        .collect();
    // A dimension that does not vary (one target, a launcher without spin) tells the
    // policy nothing: its features are blind to it (an infinite scale), so that a spin
    // the filter reads into a spinless ball cannot turn them. One that varies is
    // resolved no finer than rallyd knows it (a launcher's 150 rad/s of topspin varies
    // by 1 rad/s between throws; its estimate by 20).
    let scale: Vec<f64> = (0..dim)
        .map(|j| {
            let var = states.iter().map(|s| (s[j] - mean[j]).powi(2)).sum::<f64>() / n;
            let resolution = STATE_RESOLUTION.get(j).copied().unwrap_or(0.0);
            if var > 1e-12 {
                (var.sqrt() * length_scales[j]).max(resolution)
            } else {
                f64::INFINITY
            }
        })
        .collect();
    let standardized: Vec<DVector<f64>> = states
        .iter()
        .map(|s| DVector::from_fn(dim, |j, _| (s[j] - mean[j]) / scale[j]))
        .collect();
    let bandwidth = mean_pairwise_distance(&standardized).unwrap_or(1.0);
    let features = Features::RandomFourier(RandomFourierFeatures::standardized(
        count, &mean, &scale, bandwidth, &mut rng,
    ));
    let actions = task.action_dim();
    GaussianPolicy::contextual(
        features,
        &DVector::zeros(actions),
        &DVector::from_element(actions, sigma),
    )
}

/// What fitting the prior came to.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct ModelFit {
    /// States the prior planned a return for, of the states it was fitted on.
    pub planned: usize,
    /// Of those, the ones whose ρ lies beyond the ProMP's ±`WIDTH` σ (a stroke the ProMP
    /// can play only at its edge).
    pub clamped: usize,
    /// How the fit took those.
    pub edge: EdgePlans,
    /// The fitted mean's median distance from τ_des on fresh states, with the edge plans
    /// left out and at the edge, m.
    pub held_out_median_m: [f64; 2],
}

impl ModelFit {
    /// How the edge's plans were fitted and what that came to, in words.
    pub fn edge_choice(&self) -> String {
        let [left_out, at_edge] = self.held_out_median_m;
        let (how, chosen, other) = match self.edge {
            EdgePlans::LeftOut => ("left out", left_out, at_edge),
            EdgePlans::AtTheEdge => ("at the edge", at_edge, left_out),
        };
        format!(
            "{} of {} plans beyond the ProMP's edge, fitted with them {how} (fresh states a \
             median {chosen:.3} m from τ_des; {other:.3} m the other way)",
            self.clamped, self.planned
        )
    }
}

/// The contact-aware prior as a policy on `count` RFFs: its θ for each of `states`
/// states of the task, fitted by ridge regression ([`fit_plans`]); σ is the fit's
/// residual, at least `sigma`.
pub fn model_policy(
    task: &HittingTask,
    count: usize,
    sigma: f64,
    states: usize,
    seed: u64,
) -> (GaussianPolicy, ModelFit) {
    let mut policy = initial_policy(task, count, sigma, seed, &PRIOR_LENGTH_SCALES);
    let planned = plans(task, states, seed);
    let clamped = planned.iter().filter(|(_, t)| beyond_the_edge(t)).count();
    let (edge, held_out_median_m) = fit_plans(task, &mut policy, &planned, sigma, seed);
    let fit = ModelFit {
        planned: planned.len(),
        clamped,
        edge,
        held_out_median_m,
    };
    (policy, fit)
}

/// The prior's θ for `states` states of the task drawn from `seed`, each with its state
/// (those it plans no return for left out).
pub(crate) fn plans(task: &HittingTask, states: usize, seed: u64) -> Vec<(Vec<f64>, Vec<f64>)> {
    let mut rng = SmallRng::seed_from_u64(0x0DE1 ^ seed);
    let contexts: Vec<Vec<f64>> = (0..states)
        .map(|_| {
            let mut s = vec![0.0; task.context_dim()];
            task.sample_context(&mut rng, &mut s);
            s
        })
        .collect();
    contexts
        .into_par_iter()
        .filter_map(|s| {
            let mut theta = vec![0.0; task.action_dim()];
            task.model(&s, &mut theta).ok().map(|_| (s, theta))
        })
        .collect()
}

/// How the prior's fit takes the plans whose ρ lies beyond the ProMP's reach (θ at the
/// squashing's edge, |θ| ≈ 6.9).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EdgePlans {
    /// Left out: their extreme θ would pull their neighbours' strokes off theirs. Right
    /// where few strokes need the edge (the nominal world: 7–8 %).
    #[default]
    LeftOut,
    /// Fitted at |θ| ≤ [`EDGE_THETA`], the edge all but reached: where most strokes need
    /// it (a lively drag, slack strings), leaving them out leaves the policy to
    /// extrapolate into the very states that need the edge.
    AtTheEdge,
}

/// Whether a plan's θ has a ρ at or beyond the ProMP's edge: the inverse squashing puts
/// such a ρ at |θ| = ln(999) ≈ 6.9 (`meta_parameters_inverse`); |θ| > 6 is a ρ within a
/// quarter of a percent of the edge, or past it.
fn beyond_the_edge(theta: &[f64]) -> bool {
    theta.iter().any(|v| v.abs() > 6.0)
}

/// The θ an edge plan is fitted at: the squashing's sigmoid at 98 % of the way to the
/// edge, a value the fit can follow from its neighbours' (on the balls of a world whose
/// strokes need the edge three times in four, ±4 landed the most within 20 cm of τ_des:
/// 79 % against 73 % at ±3 and 76 % at ±5; docs/results/learning.md).
pub const EDGE_THETA: f64 = 4.0;

/// Fresh states each way of fitting is judged on: the one whose mean lands nearer τ_des
/// on them is kept.
const HELD_OUT: usize = 500;

/// `policy`'s mean fitted to the planned θ of each state (least squares: a ridge too
/// small to shrink), σ the residual's, at least `sigma`: with the edge plans left out and
/// with them at the edge, whichever lands a lower median from τ_des on [`HELD_OUT`] fresh
/// states of `task` drawn from `seed` (a world unlike the nominal one can need the edge
/// for most of its strokes). Returns the choice and both medians (left out, at the edge), m.
fn fit_plans(
    task: &HittingTask,
    policy: &mut GaussianPolicy,
    planned: &[(Vec<f64>, Vec<f64>)],
    sigma: f64,
    seed: u64,
) -> (EdgePlans, [f64; 2]) {
    let mut features = DMatrix::zeros(policy.feature_count(), planned.len());
    let mut phi = vec![0.0; policy.feature_count()];
    for (i, (s, _)) in planned.iter().enumerate() {
        policy.features().evaluate(s, &mut phi);
        features.column_mut(i).copy_from_slice(&phi);
    }
    let fitted = |edge: EdgePlans| -> (GaussianPolicy, f64) {
        let (limit, edge_weight) = match edge {
            EdgePlans::LeftOut => (f64::INFINITY, 0.0),
            EdgePlans::AtTheEdge => (EDGE_THETA, 1.0),
        };
        let actions = DMatrix::from_fn(policy.action_dim(), planned.len(), |j, i| {
            planned[i].1[j].clamp(-limit, limit)
        });
        let weights: Vec<f64> = planned
            .iter()
            .map(|(_, t)| if beyond_the_edge(t) { edge_weight } else { 1.0 })
            .collect();
        let mut candidate = policy.clone();
        // A fit that fails (too few plans) leaves θ = 0, the thesis's start, which the
        // held-out states then judge.
        let _ = candidate.fit_weighted(&features, &actions, &weights, sigma, 1e-9);
        let median = held_out_median(task, &candidate, seed);
        (candidate, median)
    };
    // Two independent solves (nalgebra's product runs on one core): one each.
    let ((left_out, left_out_median), (at_edge, at_edge_median)) = rayon::join(
        || fitted(EdgePlans::LeftOut),
        || fitted(EdgePlans::AtTheEdge),
    );
    let medians = [left_out_median, at_edge_median];
    if at_edge_median < left_out_median {
        *policy = at_edge;
        (EdgePlans::AtTheEdge, medians)
    } else {
        *policy = left_out;
        (EdgePlans::LeftOut, medians)
    }
}

/// The median distance from τ_des at which `policy`'s mean lands on [`HELD_OUT`] fresh
/// states (a ball it misses counts as infinitely far), m.
fn held_out_median(task: &HittingTask, policy: &GaussianPolicy, seed: u64) -> f64 {
    let errors = landing_errors(task, policy, HELD_OUT, 0x4E1D ^ seed);
    errors[errors.len() / 2]
}

/// How far from τ_des `policy`'s mean lands on `balls` fresh states drawn from `seed`,
/// nearest first (a ball it misses at infinity), m.
fn landing_errors(
    task: &HittingTask,
    policy: &GaussianPolicy,
    balls: usize,
    seed: u64,
) -> Vec<f64> {
    let mut errors: Vec<f64> = mean_strokes(task, policy, balls, seed, None)
        .iter()
        .map(|(context, stroke)| {
            stroke
                .outcome
                .landing
                .map_or(f64::INFINITY, |l| (l - task.target_of(context)).xy().norm())
        })
        .collect();
    errors.sort_by(f64::total_cmp);
    errors
}

/// The prior of `task` as `--algo model` ships it: fitted on `features` RFFs over
/// `[policy] model_states` states, σ at the exploration floor (rallyd plays its mean).
pub(crate) fn prior_policy(
    task: &HittingTask,
    config: &LearnConfig,
    features: usize,
    seed: u64,
) -> (GaussianPolicy, ModelFit) {
    let sigma = config.policy.min_sigma;
    let (policy, fit) = model_policy(task, features, sigma, config.policy.model_states, seed);
    (policy.with_max_sigma(sigma), fit)
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;
    use crate::run::task;
    use rally_core::scene::WorldConfig;

    fn config() -> LearnConfig {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/learn.toml");
        LearnConfig::load(Some(&root)).unwrap()
    }

    /// The median distance from τ_des at which `policy`'s mean lands on fresh balls
    /// (other balls than those a fit is judged on).
    fn landing_median(task: &HittingTask, policy: &GaussianPolicy) -> f64 {
        let errors = landing_errors(task, policy, 400, 0x7E57);
        let landed = errors.partition_point(|e| e.is_finite());
        assert!(landed > 380, "{landed} of 400 landed");
        errors[landed / 2]
    }

    /// The same plans, fitted on features at the prior's length scales and at every
    /// dimension's spread: the first land nearer τ_des (they resolve where the ball
    /// crosses the plane, which decides the posture at the hit).
    #[test]
    fn the_priors_length_scales_fit_its_strokes_nearer_than_isotropic_features() {
        let task = task(&config()).unwrap();
        let planned = plans(&task, 3000, 5);
        let fitted = |scales: &[f64; CONTEXT_DIM]| {
            let mut policy = initial_policy(&task, 1024, 0.01, 1, scales);
            fit_plans(&task, &mut policy, &planned, 0.01, 1);
            landing_median(&task, &policy)
        };
        let (scaled, isotropic) = (fitted(&PRIOR_LENGTH_SCALES), fitted(&ISOTROPIC));
        println!(
            "landing median on 3000 plans: {scaled:.3} m at the prior's length scales, {isotropic:.3} m isotropic"
        );
        assert!(
            scaled < 0.8 * isotropic,
            "at the prior's length scales {scaled:.3} m, isotropic {isotropic:.3} m"
        );
    }

    /// In a world whose strokes need the ProMP's edge most of the time (slack strings, a
    /// lively drag, the racket tilted back), fitting those plans at the edge lands the
    /// prior nearer τ_des than leaving them out — on the held-out balls the fit chooses
    /// by, and on other fresh balls — and the fit chooses it; in the model's own world,
    /// where few strokes need the edge, how they are fitted barely matters.
    #[test]
    fn where_most_strokes_need_the_promps_edge_the_fit_takes_them_there() {
        let nominal = task(&config()).unwrap();
        let slack = nominal
            .replanned(&WorldConfig {
                racket_restitution_factor: 0.85,
                racket_tilt_deg: [0.0, -3.0, -2.0],
                drag_factor: 1.5,
                ..WorldConfig::default()
            })
            .unwrap();
        for (name, task) in [("slack", &slack), ("nominal", &nominal)] {
            let planned = plans(task, 3000, 5);
            let edge = planned.iter().filter(|(_, t)| beyond_the_edge(t)).count() as f64
                / planned.len() as f64;
            let mut chosen = initial_policy(task, 1024, 0.01, 1, &PRIOR_LENGTH_SCALES);
            let (choice, held_out) = fit_plans(task, &mut chosen, &planned, 0.01, 1);
            let chosen = landing_median(task, &chosen);
            println!(
                "{name}: {:.0} % of plans at the edge; chose {choice:?} (held out: {:.3} m left \
                 out, {:.3} m at the edge); fresh balls {chosen:.3} m",
                100.0 * edge,
                held_out[0],
                held_out[1]
            );
            if edge > 0.5 {
                assert_eq!(choice, EdgePlans::AtTheEdge, "{name}: {held_out:?}");
                assert!(held_out[1] < 0.85 * held_out[0], "{name}: {held_out:?}");
                assert!(
                    chosen < 0.85 * held_out[0],
                    "{name}: {chosen} vs {held_out:?}"
                );
            } else {
                assert!(
                    (held_out[1] - held_out[0]).abs() < 0.1 * held_out[0],
                    "{name}: {held_out:?}"
                );
            }
        }
    }
}
