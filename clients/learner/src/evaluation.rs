//! A policy's hit rate and cost on fresh throws, and on the batch it just played.

use nalgebra::Vector3;
use rally_core::court::Fate;
use rally_core::hitting::{CONTEXT_DIM, HittingTask, Stroke, TARGET_INDICES};
use rally_core::policy::GaussianPolicy;
use rally_core::policy_search::{Batch, Task, column};
use rand::SeedableRng;
use rand::rngs::SmallRng;
use rayon::prelude::*;
use serde::Serialize;

/// How a policy did over a set of balls.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Evaluation {
    pub balls: usize,
    pub hits: usize,
    pub hit_rate: f64,
    /// The share of balls returned: over the net and in the opponent's half.
    pub return_rate: f64,
    /// The share of balls hit into the net.
    pub net_rate: f64,
    pub mean_cost: f64,
    /// Mean distance of the hit balls' landing points from τ_des, m (NaN with no hit).
    pub landing_error: f64,
    /// The share of strokes that ask a motor for more than its torque limit on the way
    /// to the hit (counted as misses).
    pub strained: f64,
}

impl Evaluation {
    /// Over strokes, each with the τ_des it was played for.
    fn of(strokes: impl Iterator<Item = (Stroke, Vector3<f64>)>) -> Self {
        let (mut balls, mut hits, mut cost, mut landing, mut strained) = (0, 0, 0.0, 0.0, 0);
        let (mut returns, mut net) = (0, 0);
        for (stroke, target) in strokes {
            balls += 1;
            cost += stroke.cost;
            strained += usize::from(stroke.demand.torque > 0.0);
            returns += usize::from(stroke.returned());
            net += usize::from(stroke.judged.is_some_and(|j| j.fate == Fate::Net));
            if stroke.hit() {
                hits += 1;
                if let Some(at) = stroke.outcome.landing {
                    landing += (at - target).xy().norm();
                }
            }
        }
        Self {
            balls,
            hits,
            hit_rate: hits as f64 / balls.max(1) as f64,
            return_rate: returns as f64 / balls.max(1) as f64,
            net_rate: net as f64 / balls.max(1) as f64,
            mean_cost: cost / balls.max(1) as f64,
            landing_error: if hits > 0 {
                landing / hits as f64
            } else {
                f64::NAN
            },
            strained: strained as f64 / balls.max(1) as f64,
        }
    }
}

/// The policy's mean (no exploration) on `balls` fresh throws drawn from `seed`.
pub fn evaluate(
    task: &HittingTask,
    policy: &GaussianPolicy,
    balls: usize,
    seed: u64,
) -> Evaluation {
    let strokes = mean_strokes(task, policy, balls, seed, None);
    Evaluation::of(
        strokes
            .into_iter()
            .map(|(context, stroke)| (stroke, task.target_of(&context))),
    )
}

/// The strokes of the policy's mean on `balls` fresh throws drawn from `seed`, each with
/// its state; `told` puts that τ_des in every state instead of the task's own draw.
pub fn mean_strokes(
    task: &HittingTask,
    policy: &GaussianPolicy,
    balls: usize,
    seed: u64,
    told: Option<[f64; 2]>,
) -> Vec<([f64; CONTEXT_DIM], Stroke)> {
    mean_actions(
        policy,
        balls,
        seed,
        |rng, context| {
            task.sample_context(rng, context);
            if let Some(target) = told {
                context[TARGET_INDICES].copy_from_slice(&target);
            }
        },
        |context, theta, _| task.evaluate(context, theta),
    )
}

/// What `play` makes of the policy's mean on `balls` states that `draw` makes, each ball
/// with its own generator from `seed` (so a ball's result does not depend on the others
/// or on the threads), each with its state.
pub fn mean_actions<T: Send>(
    policy: &GaussianPolicy,
    balls: usize,
    seed: u64,
    draw: impl Fn(&mut SmallRng, &mut [f64; CONTEXT_DIM]) + Sync,
    play: impl Fn(&[f64; CONTEXT_DIM], &[f64], &mut SmallRng) -> T + Sync,
) -> Vec<([f64; CONTEXT_DIM], T)> {
    (0..balls)
        .into_par_iter()
        .map(|ball| {
            let mut rng = SmallRng::seed_from_u64(seed ^ (ball as u64).wrapping_mul(0x9E37_79B9));
            let mut context = [0.0; CONTEXT_DIM];
            draw(&mut rng, &mut context);
            let played = play(&context, &policy.mean_of(&context), &mut rng);
            (context, played)
        })
        .collect()
}

/// How the batch's own episodes went (the rollouts are deterministic in (s, θ), so
/// replaying them gives the strokes the learner saw).
pub fn of_batch(task: &HittingTask, batch: &Batch) -> Evaluation {
    let strokes = (0..batch.len()).map(|i| {
        let context = column(&batch.contexts, i);
        (
            task.evaluate(context, batch.action_of(i)),
            task.target_of(context),
        )
    });
    Evaluation::of(strokes)
}
