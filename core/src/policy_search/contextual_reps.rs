//! Contextual REPS (Kupcsik et al. 2013; Deisenroth, Neumann & Peters 2013, §2.4.3): REPS
//! whose weights are measured against a value baseline V(s) = vᵀψ(s) of the context, so
//! that an episode counts for how much better it did than its context allows, not for
//! having drawn an easy ball. The dual
//!
//!   g(η, v) = ηε + vᵀψ̂ + η log (1/N) Σᵢ exp((Rᵢ − vᵀψᵢ)/η),   ψ̂ = (1/N) Σᵢ ψᵢ,
//!
//! is jointly convex (η times a log-sum-exp of an affine map: a perspective), with
//! ∂g/∂η = ε − KL(p ‖ u), ∂g/∂v = ψ̂ − E_p[ψ] and Hessian Cov_p([a; ψ])/η, aᵢ the
//! exponents and p the normalised weights. It is minimised by Newton's method with a
//! backtracking line search keeping η > 0 — a few-dozen-dimensional smooth convex
//! problem for which a damped Newton step, written here, converges in a handful of
//! iterations. At the optimum the weighted context features match the batch's
//! (E_p[ψ] = ψ̂, softened by a small ridge on v): the reweighting moves θ, not the
//! context distribution.
//!
//! The batches of the last `memory` iterations are reused (without importance weights,
//! as REPS implementations commonly do): the weighted ML fit of an RFF policy needs more
//! samples than one batch holds.

use std::collections::VecDeque;

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::{Batch, DualSolution, PolicyUpdate, Update, UpdateError, neutral_only, solve_dual};
use crate::policy::GaussianPolicy;
use crate::risk::Objective;

/// The features ψ(s) of the value baseline, of the context standardised over the batch
/// (dimensions that do not vary are left out).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Baseline {
    /// No baseline: REPS with the batches reused, to compare against.
    None,
    /// ψ(s) = s: V linear in the context.
    Linear,
    /// ψ(s) = [s; sᵢsⱼ for i ≤ j]: V quadratic in the context, the survey's choice.
    Quadratic,
}

/// The contextual dual's solution for one batch.
#[derive(Clone, Debug, PartialEq)]
pub struct ContextualDual {
    /// η, the dual's temperature.
    pub eta: f64,
    /// v, the baseline's weights on ψ.
    pub value: DVector<f64>,
    /// The normalised weights p (sum 1).
    pub weights: Vec<f64>,
    /// KL(p ‖ uniform): ε unless the bound cannot bind.
    pub kl: f64,
    /// The dual's value at (η, v).
    pub dual: f64,
    /// The ridge α that made the bound bind, in units of the returns' spread (∞: none
    /// did, and these are plain REPS's weights).
    pub ridge: f64,
}

/// Newton iterations at most; each is one (k+1)-square solve.
const NEWTON_ITERATIONS: usize = 100;

/// The ridges α of the dual's α‖v‖²/2 tried in turn, in units of the returns' spread.
/// The ridge softens the feature match to E_p[ψ] = ψ̂ + αv. Matching a few dozen
/// moments of a few hundred contexts exactly can leave the KL bound slack: the optimum
/// is then at η → 0, the weights of a linear programme, numerically all on one episode
/// (seen on the hitting task with the quadratic baseline and 200 episodes at ε = 2). A
/// larger ridge makes the bound bind again; as α → ∞ the baseline vanishes and the dual
/// is plain REPS's, which always binds — the last resort.
const VALUE_RIDGES: [f64; 4] = [1e-3, 1e-2, 1e-1, 1.0];

/// Minimises the contextual dual for `returns` with baseline features `psi` (one column
/// per episode, no constant feature: the bias is η's normalisation) and KL bound
/// `epsilon`.
pub fn solve_contextual_dual(
    returns: &[f64],
    psi: &DMatrix<f64>,
    epsilon: f64,
) -> Result<ContextualDual, UpdateError> {
    let n = returns.len();
    if psi.ncols() != n {
        return Err(UpdateError::Numerical(
            "contextual REPS: one baseline feature column per return",
        ));
    }
    if let Some(r) = returns.iter().find(|r| !r.is_finite()) {
        return Err(UpdateError::NonFiniteReturn(*r));
    }
    let plain = solve_dual(returns, epsilon)?;
    let mean = returns.iter().sum::<f64>() / n as f64;
    let spread = (returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
    let without_baseline = |plain: DualSolution| ContextualDual {
        eta: plain.eta,
        value: DVector::zeros(psi.nrows()),
        weights: plain.weights,
        kl: plain.kl,
        dual: plain.dual,
        ridge: f64::INFINITY,
    };
    if !plain.eta.is_finite() || spread == 0.0 || psi.nrows() == 0 {
        return Ok(without_baseline(plain));
    }
    // Returns in units of their spread, so that η and v are O(1); REPS's weights do not
    // change under an affine map of R.
    let mut dual = Dual {
        returns: returns.iter().map(|r| (r - mean) / spread).collect(),
        psi,
        psi_mean: psi.column_mean(),
        epsilon,
        ridge: VALUE_RIDGES[0],
    };
    for ridge in VALUE_RIDGES {
        dual.ridge = ridge;
        if let Some((x, g, eval)) = dual.minimise(plain.eta / spread) {
            return Ok(ContextualDual {
                eta: x[0] * spread,
                value: x.rows(1, psi.nrows()) * spread,
                kl: epsilon - eval.gradient[0],
                weights: eval.weights,
                dual: g * spread + mean,
                ridge,
            });
        }
    }
    Ok(without_baseline(plain))
}

/// The dual of one batch, in standardised returns, with one ridge.
struct Dual<'a> {
    returns: Vec<f64>,
    psi: &'a DMatrix<f64>,
    psi_mean: DVector<f64>,
    epsilon: f64,
    ridge: f64,
}

impl Dual<'_> {
    /// Newton's method from (η₀, v = 0); None unless it converges to an interior
    /// optimum (η > 0, gradient ~ 0, the KL bound spent).
    fn minimise(&self, eta: f64) -> Option<(DVector<f64>, f64, Evaluation)> {
        let (n, k) = (self.returns.len(), self.psi.nrows());
        let mut x = DVector::zeros(k + 1);
        x[0] = eta;
        let mut eval = Evaluation::new(n, k);
        let mut g = eval.at(self, &x, true);
        for _ in 0..NEWTON_ITERATIONS {
            if eval.gradient.norm() < 1e-9 {
                return Some((x, g, eval));
            }
            let mut hessian = eval.hessian.clone();
            let damping = 1e-12 * hessian.diagonal().max();
            for i in 0..=k {
                hessian[(i, i)] += damping;
            }
            let step = -hessian.cholesky()?.solve(&eval.gradient);
            let slope = eval.gradient.dot(&step);
            let mut t = 1.0;
            loop {
                let candidate = &x + t * &step;
                if candidate[0] > 0.0 {
                    let value = eval.at(self, &candidate, false);
                    if value <= g + 1e-4 * t * slope {
                        x = candidate;
                        break;
                    }
                }
                t *= 0.5;
                if t < 1e-10 {
                    return None;
                }
            }
            g = eval.at(self, &x, true);
        }
        None
    }
}

/// g, its gradient and Hessian at one (η, v), with their buffers.
struct Evaluation {
    exponents: Vec<f64>,
    weights: Vec<f64>,
    gradient: DVector<f64>,
    hessian: DMatrix<f64>,
}

impl Evaluation {
    fn new(n: usize, k: usize) -> Self {
        Self {
            exponents: vec![0.0; n],
            weights: vec![0.0; n],
            gradient: DVector::zeros(k + 1),
            hessian: DMatrix::zeros(k + 1, k + 1),
        }
    }

    /// g(x), x = [η; v]; the weights always, the gradient and Hessian when `derivatives`.
    fn at(&mut self, dual: &Dual, x: &DVector<f64>, derivatives: bool) -> f64 {
        let (returns, psi, psi_mean) = (&dual.returns, dual.psi, &dual.psi_mean);
        let (epsilon, ridge) = (dual.epsilon, dual.ridge);
        let (n, k) = (returns.len(), psi.nrows());
        let eta = x[0];
        let value = x.rows(1, k);
        for (i, a) in self.exponents.iter_mut().enumerate() {
            *a = (returns[i] - value.dot(&psi.column(i))) / eta;
        }
        let top = self
            .exponents
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        let mut sum = 0.0;
        for (w, a) in self.weights.iter_mut().zip(&self.exponents) {
            *w = (a - top).exp();
            sum += *w;
        }
        self.weights.iter_mut().for_each(|w| *w /= sum);
        let log_mean_exp = top + sum.ln() - (n as f64).ln();
        let g = eta * epsilon
            + value.dot(psi_mean)
            + eta * log_mean_exp
            + 0.5 * ridge * value.norm_squared();
        if derivatives {
            // z = [a; ψ]: its weighted mean and covariance.
            let mut z_mean = DVector::<f64>::zeros(k + 1);
            for i in 0..n {
                let w = self.weights[i];
                z_mean[0] += w * self.exponents[i];
                for f in 0..k {
                    z_mean[1 + f] += w * psi[(f, i)];
                }
            }
            self.hessian.fill(0.0);
            let mut z = DVector::<f64>::zeros(k + 1);
            for i in 0..n {
                z[0] = self.exponents[i] - z_mean[0];
                for f in 0..k {
                    z[1 + f] = psi[(f, i)] - z_mean[1 + f];
                }
                self.hessian.ger(self.weights[i] / eta, &z, &z, 1.0);
            }
            for f in 0..k {
                self.hessian[(1 + f, 1 + f)] += ridge;
            }
            self.gradient[0] = epsilon + log_mean_exp - z_mean[0];
            for f in 0..k {
                self.gradient[1 + f] = psi_mean[f] - z_mean[1 + f] + ridge * value[f];
            }
        }
        g
    }
}

/// The baseline's features of every context (columns of `contexts`), standardised.
pub fn baseline_features(contexts: &DMatrix<f64>, baseline: Baseline) -> DMatrix<f64> {
    let n = contexts.ncols();
    let mean = contexts.column_mean();
    let varying: Vec<(usize, f64)> = (0..contexts.nrows())
        .filter_map(|d| {
            let sd = (contexts
                .row(d)
                .iter()
                .map(|c| (c - mean[d]).powi(2))
                .sum::<f64>()
                / n as f64)
                .sqrt();
            (sd > 1e-12 * (1.0 + mean[d].abs())).then_some((d, sd))
        })
        .collect();
    let m = varying.len();
    let rows = match baseline {
        Baseline::None => return DMatrix::zeros(0, n),
        Baseline::Linear => m,
        Baseline::Quadratic => m + m * (m + 1) / 2,
    };
    let mut psi = DMatrix::zeros(rows, n);
    for i in 0..n {
        let z: Vec<f64> = varying
            .iter()
            .map(|&(d, sd)| (contexts[(d, i)] - mean[d]) / sd)
            .collect();
        psi.view_mut((0, i), (m, 1)).copy_from_slice(&z);
        if baseline == Baseline::Quadratic {
            let mut row = m;
            for a in 0..m {
                for b in a..m {
                    psi[(row, i)] = z[a] * z[b];
                    row += 1;
                }
            }
        }
    }
    psi
}

/// Contextual REPS's settings (config/learn.toml's `[creps]`): REPS against a value
/// baseline of the context, with the weighted ML fit of A.6–A.10, over the last `memory`
/// batches.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContextualReps {
    /// The KL bound ε of an update.
    pub epsilon: f64,
    /// The baseline V(s) the advantages are taken against.
    pub baseline: Baseline,
    /// Past batches' episodes kept and weighed with the new.
    pub memory: usize,
    /// No σ goes below this.
    pub min_sigma: f64,
    /// Ridge of the weighted fit, relative to its largest diagonal entry.
    pub ridge: f64,
    /// Draws of θ per episode until the task admits it ([`super::Task::admissible`]): the
    /// weighted fit takes the truncated exploration as it is (the KL bound is then to
    /// what was played).
    pub draws: usize,
}

impl ContextualReps {
    /// A learner for `objective` with no batch yet (the state one run accumulates), or
    /// the refusal of a risk objective.
    pub fn start(self, objective: Objective) -> Result<ContextualRepsState, UpdateError> {
        neutral_only(&objective, "contextual REPS")?;
        Ok(ContextualRepsState {
            settings: self,
            objective,
            past: VecDeque::new(),
        })
    }
}

/// What contextual REPS remembers: the last `memory` batches.
#[derive(Clone, Debug)]
pub struct ContextualRepsState {
    settings: ContextualReps,
    /// Neutral: the survey's contextual REPS maximises the mean.
    objective: Objective,
    past: VecDeque<Batch>,
}

impl ContextualRepsState {
    /// The remembered batches as one.
    fn pooled(&self) -> Batch {
        let n: usize = self.past.iter().map(Batch::len).sum();
        let first = &self.past[0];
        let columns = |pick: fn(&Batch) -> &DMatrix<f64>| {
            let mut out = DMatrix::zeros(pick(first).nrows(), n);
            let mut at = 0;
            for batch in &self.past {
                out.columns_mut(at, batch.len()).copy_from(pick(batch));
                at += batch.len();
            }
            out
        };
        Batch {
            contexts: columns(|b| &b.contexts),
            features: columns(|b| &b.features),
            actions: columns(|b| &b.actions),
            returns: self
                .past
                .iter()
                .flat_map(|b| b.returns.iter().copied())
                .collect(),
        }
    }
}

impl PolicyUpdate for ContextualRepsState {
    fn draws(&self) -> usize {
        self.settings.draws
    }

    /// Risk-neutral, as the survey's; for a risk objective use REPS on the utility.
    fn update(
        &mut self,
        policy: &mut GaussianPolicy,
        batch: &Batch,
    ) -> Result<Update, UpdateError> {
        if self.past.len() >= self.settings.memory.max(1) {
            self.past.pop_front();
        }
        self.past.push_back(batch.clone());
        let pooled = self.pooled();
        let ContextualReps {
            epsilon,
            baseline,
            min_sigma,
            ridge,
            ..
        } = self.settings;
        let psi = baseline_features(&pooled.contexts, baseline);
        let solution = solve_contextual_dual(&pooled.returns, &psi, epsilon)?;
        let update = Update::refit(policy, &pooled, &solution.weights, min_sigma, ridge);
        Ok(update?.with_eta(solution.eta))
    }

    fn objective(&self) -> Objective {
        self.objective
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand::rngs::SmallRng;
    use rand_distr::{Distribution, StandardNormal};

    fn normal(rng: &mut SmallRng) -> f64 {
        StandardNormal.sample(rng)
    }

    /// Contexts in 3-D (one constant), returns that depend on them strongly.
    fn problem(n: usize, seed: u64) -> (DMatrix<f64>, Vec<f64>) {
        let mut rng = SmallRng::seed_from_u64(seed);
        let contexts = DMatrix::from_fn(3, n, |d, _| if d == 2 { 0.6 } else { normal(&mut rng) });
        let returns = (0..n)
            .map(|i| {
                let s = contexts.column(i);
                -3.0 * s[0] * s[0] + 2.0 * s[1] + 0.5 * normal(&mut rng) - 40.0
            })
            .collect();
        (contexts, returns)
    }

    #[test]
    fn without_baseline_features_it_is_plain_reps() {
        let returns = [1.0, 2.0, 3.0, 4.0, 5.0];
        let solution = solve_contextual_dual(&returns, &DMatrix::zeros(0, 5), 0.5).unwrap();
        let plain = solve_dual(&returns, 0.5).unwrap();
        assert!((solution.eta - plain.eta).abs() < 1e-9);
        for (a, b) in solution.weights.iter().zip(&plain.weights) {
            assert!((a - b).abs() < 1e-12);
        }
    }

    /// The dual's optimality conditions: KL(p ‖ u) = ε and E_p[ψ] = ψ̂, at every scale.
    #[test]
    fn the_optimum_matches_features_and_spends_the_bound() {
        for (n, epsilon, scale) in [(100, 0.5, 1.0), (300, 1.0, 1e4), (1000, 0.1, 1e-3)] {
            let (contexts, returns) = problem(n, n as u64);
            let returns: Vec<f64> = returns.iter().map(|r| r * scale).collect();
            for baseline in [Baseline::Linear, Baseline::Quadratic] {
                let psi = baseline_features(&contexts, baseline);
                assert_eq!(
                    psi.nrows(),
                    if baseline == Baseline::Linear { 2 } else { 5 }
                );
                let solution = solve_contextual_dual(&returns, &psi, epsilon).unwrap();
                assert!((solution.kl - epsilon).abs() < 1e-6, "KL {}", solution.kl);
                let weighted = &psi * DVector::from_row_slice(&solution.weights);
                let mean = psi.column_mean();
                let spread = {
                    let m = returns.iter().sum::<f64>() / n as f64;
                    (returns.iter().map(|r| (r - m).powi(2)).sum::<f64>() / n as f64).sqrt()
                };
                let softened = mean + solution.ridge * &solution.value / spread;
                assert!((weighted - softened).norm() < 1e-6, "{baseline:?}, n = {n}");
            }
        }
    }

    /// The minimum is a minimum: every nearby (η, v) gives a larger g.
    #[test]
    fn the_solution_minimises_the_dual() {
        let (contexts, returns) = problem(200, 3);
        let psi = baseline_features(&contexts, Baseline::Quadratic);
        let solution = solve_contextual_dual(&returns, &psi, 0.5).unwrap();
        let g = |eta: f64, v: &DVector<f64>| {
            let a: Vec<f64> = (0..200)
                .map(|i| (returns[i] - v.dot(&psi.column(i))) / eta)
                .collect();
            let top = a.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let lme = top + (a.iter().map(|x| (x - top).exp()).sum::<f64>() / 200.0).ln();
            let spread = {
                let m = returns.iter().sum::<f64>() / 200.0;
                (returns.iter().map(|r| (r - m).powi(2)).sum::<f64>() / 200.0).sqrt()
            };
            eta * 0.5
                + v.dot(&psi.column_mean())
                + eta * lme
                + 0.5 * solution.ridge * v.norm_squared() / spread
        };
        let best = g(solution.eta, &solution.value);
        assert!((best - solution.dual).abs() < 1e-9 * best.abs().max(1.0));
        for k in 0..=psi.nrows() {
            for h in [-1e-3, 1e-3] {
                let (mut eta, mut v) = (solution.eta, solution.value.clone());
                if k == 0 {
                    eta *= 1.0 + h;
                } else {
                    v[k - 1] += h * solution.eta;
                }
                assert!(g(eta, &v) > best, "direction {k}");
            }
        }
    }

    /// A baseline that explains the context's part of the return leaves weights that
    /// rank episodes by their own luck: with returns a quadratic of the context plus
    /// noise, the weights follow the noise, not the context.
    #[test]
    fn the_baseline_takes_out_what_the_context_explains() {
        let mut rng = SmallRng::seed_from_u64(11);
        let n = 2000;
        let contexts = DMatrix::from_fn(2, n, |_, _| normal(&mut rng));
        let luck: Vec<f64> = (0..n).map(|_| normal(&mut rng)).collect();
        let returns: Vec<f64> = (0..n)
            .map(|i| 10.0 * contexts[(0, i)] - 5.0 * contexts[(1, i)].powi(2) + luck[i])
            .collect();
        let psi = baseline_features(&contexts, Baseline::Quadratic);
        let with = solve_contextual_dual(&returns, &psi, 0.5).unwrap();
        let without = solve_dual(&returns, 0.5).unwrap();
        let correlation = |w: &[f64], x: &[f64]| {
            let (mw, mx) = (
                w.iter().sum::<f64>() / n as f64,
                x.iter().sum::<f64>() / n as f64,
            );
            let cov: f64 = w.iter().zip(x).map(|(a, b)| (a - mw) * (b - mx)).sum();
            let vw: f64 = w.iter().map(|a| (a - mw).powi(2)).sum();
            let vx: f64 = x.iter().map(|b| (b - mx).powi(2)).sum();
            cov / (vw * vx).sqrt()
        };
        let log_with: Vec<f64> = with.weights.iter().map(|w| w.ln()).collect();
        let log_without: Vec<f64> = without.weights.iter().map(|w| w.ln()).collect();
        // log p = (R − V(s))/η + const: exactly linear in the luck once V fits.
        assert!(correlation(&log_with, &luck) > 0.99);
        assert!(correlation(&log_without, &luck) < 0.2);
    }

    /// Many moments of few contexts and a loose bound: matched exactly, the bound goes
    /// slack and the optimum to η → 0; the ridge is raised until it binds again.
    #[test]
    fn a_slack_bound_is_made_to_bind() {
        let mut rng = SmallRng::seed_from_u64(5);
        let n = 60;
        let contexts = DMatrix::from_fn(5, n, |_, _| normal(&mut rng));
        let returns: Vec<f64> = (0..n).map(|_| normal(&mut rng)).collect();
        let psi = baseline_features(&contexts, Baseline::Quadratic);
        assert_eq!(psi.nrows(), 20);
        let solution = solve_contextual_dual(&returns, &psi, 2.5).unwrap();
        assert!((solution.kl - 2.5).abs() < 1e-6, "KL {}", solution.kl);
        assert!(solution.ridge > VALUE_RIDGES[0], "ridge {}", solution.ridge);
        let top = solution.weights.iter().copied().fold(0.0, f64::max);
        assert!(top < 0.5, "weight {top} on one episode");
    }
}
