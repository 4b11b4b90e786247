//! Synthetic demonstrations for the WAM: no kinesthetic recordings exist here, so
//! strokes are made the way a teacher would move the arm. For each hit state — where
//! the strings meet the ball, their normal and their velocity (the hitting task's
//! contact-aware prior supplies them, `hitting::aimed_strokes`) — IK gives the joint
//! angles and the Jacobian's pseudo-inverse the joint velocities; each stroke then runs
//! rest → hit → follow-through → rest as quintic segments (continuous in
//! position, velocity and acceleration), with the small variations in timing, amplitude
//! and posture a human adds.

use nalgebra::{DMatrix, DVector, Point3, Vector3, Vector6};
use rand::SeedableRng;
use rand::rngs::SmallRng;
use rand_distr::{Distribution, StandardNormal};

use super::demonstration::Demonstration;
use crate::robot::{Arm, Frame, HittingArea, IkOptions};

/// How synthetic strokes are made.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StrokeOptions {
    /// Samples per second.
    pub rate: f64,
    /// Relative spread (1σ) of durations; amplitudes get twice it.
    pub variation: f64,
    /// The seed of their variation.
    pub seed: u64,
}

impl Default for StrokeOptions {
    fn default() -> Self {
        Self {
            rate: 500.0,
            variation: 0.05,
            seed: 1,
        }
    }
}

/// A stroke and its ground truth.
#[derive(Clone, Debug, PartialEq)]
pub struct SyntheticStroke {
    /// The stroke as a demonstration would record it.
    pub demonstration: Demonstration,
    /// When the racket meets the ball, s from the start.
    pub hit_time: f64,
    /// Where, m.
    pub hit_point: Point3<f64>,
    /// The joint positions at the hit, rad.
    pub hit_q: DVector<f64>,
    /// The joint velocities at the hit, rad/s.
    pub hit_qd: DVector<f64>,
}

/// No racket pose facing the ball at a point is within reach.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("no racket pose facing the ball at ({x:.3}, {y:.3}, {z:.3}) is within reach")]
pub struct Unreachable {
    /// The point's x, m.
    pub x: f64,
    /// Its y, m.
    pub y: f64,
    /// Its z, m.
    pub z: f64,
}

/// Where a stroke meets the ball: the strings' centre (the arm's root frame), the face
/// normal and the strings' velocity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HitState {
    /// The racket's centre, m.
    pub point: Point3<f64>,
    /// Its face's unit normal.
    pub normal: Vector3<f64>,
    /// Its strings' velocity, m/s.
    pub velocity: Vector3<f64>,
}

/// Strokes through the given hit states (e.g. the contact-aware prior's, so that the
/// demonstrations span the faces and speeds that aim a return).
pub fn strokes_through(
    arm: &Arm,
    head: &Frame,
    area: &HittingArea,
    hits: &[HitState],
    options: &StrokeOptions,
) -> Result<Vec<SyntheticStroke>, Unreachable> {
    let mut rng = SmallRng::seed_from_u64(options.seed ^ 0x5eed);
    let unreachable = |p: &Point3<f64>| Unreachable {
        x: p.x,
        y: p.y,
        z: p.z,
    };
    let Some(first) = hits.first() else {
        return Ok(Vec::new());
    };
    // The hit nearest the others' mean anchors the one arm configuration every stroke
    // shares (a redundant arm has many): solve outwards from it, each hit seeded by its
    // nearest solved neighbour and taking the solution nearest that seed.
    let mean = hits.iter().fold(Vector6::zeros(), |acc, h| acc + key(h)) / hits.len() as f64;
    let gap = |h: &HitState, k: &Vector6<f64>| (key(h) - k).norm();
    let centre = hits
        .iter()
        .min_by(|a, b| gap(a, &mean).total_cmp(&gap(b, &mean)))
        .unwrap_or(first);
    // IK starts for the anchor from the rest posture, which every stroke shares.
    let rest = &crate::robot::REST[..arm.dof().min(7)];
    // A hit posture 0.1 rad inside every range leaves the swing through it room.
    let ik = IkOptions {
        limit_margin: 0.1,
        ..IkOptions::default()
    };
    let (_, reference) = area
        .reach_facing(arm, head, &centre.point, &centre.normal, rest, &ik)
        .ok_or_else(|| unreachable(&centre.point))?;
    let anchor = key(centre);
    let mut order: Vec<usize> = (0..hits.len()).collect();
    order.sort_by(|&a, &b| gap(&hits[a], &anchor).total_cmp(&gap(&hits[b], &anchor)));
    let mut solved: Vec<(Vector6<f64>, DVector<f64>)> = vec![(anchor, reference.q)];
    let mut postures = vec![DVector::zeros(0); hits.len()];
    let reach = Reach {
        arm,
        head,
        area,
        ik,
        centre: *centre,
        rest,
    };
    let mut hits = hits.to_vec();
    for k in order {
        let (hit, q) = reach
            .solve(hits[k], &solved)
            .ok_or_else(|| unreachable(&hits[k].point))?;
        hits[k] = hit;
        solved.push((key(&hit), q.clone()));
        postures[k] = q;
    }
    let strokes = hits
        .into_iter()
        .zip(postures)
        .map(|(hit, q)| stroke(arm, head, &hit, q, options, &mut rng))
        .collect();
    Ok(strokes)
}

/// Reaching the hits outwards from the centre one, in one arm configuration.
struct Reach<'a> {
    arm: &'a Arm,
    head: &'a Frame,
    area: &'a HittingArea,
    ik: IkOptions,
    centre: HitState,
    rest: &'a [f64],
}

impl Reach<'_> {
    /// The posture for `hit`, seeded by the nearest of the hits `solved` so far (their
    /// keys and postures, the anchor first) and within SAME_CONFIGURATION of that seed;
    /// where there is none, the hit moves a tenth of the way to the centre and tries
    /// again, up to eight times. The hit as reached, and its posture.
    fn solve(
        &self,
        mut hit: HitState,
        solved: &[(Vector6<f64>, DVector<f64>)],
    ) -> Option<(HitState, DVector<f64>)> {
        // A solution more than this far (rad, any joint) from its neighbour's is another
        // configuration.
        const SAME_CONFIGURATION: f64 = 1.0;
        let gap = |h: &HitState, k: &Vector6<f64>| (key(h) - k).norm();
        let (arm, head, area, ik, centre) =
            (self.arm, self.head, self.area, &self.ik, &self.centre);
        for _ in 0..8 {
            let seed = solved
                .iter()
                .min_by(|a, b| gap(&hit, &a.0).total_cmp(&gap(&hit, &b.0)))
                .map(|(_, q)| q.clone())
                .unwrap_or_else(|| DVector::from_column_slice(self.rest));
            let near = |q: &DVector<f64>| (q - &seed).amax() < SAME_CONFIGURATION;
            let solution = area
                .reach_facing(arm, head, &hit.point, &hit.normal, seed.as_slice(), ik)
                .or_else(|| {
                    let anchor = solved[0].1.as_slice();
                    area.reach_facing(arm, head, &hit.point, &hit.normal, anchor, ik)
                })
                .map(|(_, s)| s)
                .filter(|s| near(&s.q));
            if let Some(solution) = solution {
                return Some((hit, solution.q));
            }
            hit.point = centre.point + (hit.point - centre.point) * 0.9;
            hit.normal = (centre.normal + (hit.normal - centre.normal) * 0.9).normalize();
        }
        None
    }
}

/// A hit as a point in (position, face normal) space, for nearest neighbours.
fn key(hit: &HitState) -> Vector6<f64> {
    let (p, n) = (hit.point.coords, hit.normal);
    Vector6::new(p.x, p.y, p.z, n.x, n.y, n.z)
}

fn stroke(
    arm: &Arm,
    head: &Frame,
    hit: &HitState,
    hit_q: DVector<f64>,
    options: &StrokeOptions,
    rng: &mut SmallRng,
) -> SyntheticStroke {
    let dof = arm.dof();
    let spread = options.variation;
    let hit_qd = hit_velocities(arm, head, hit, &hit_q);
    // The posture at rest varies by about 1° per joint.
    let posture: Vec<f64> = (0..dof).map(|_| 0.02 * normal(rng)).collect();
    let rest = inside(
        arm,
        DVector::from_fn(dof, |i, _| {
            crate::robot::REST.get(i).copied().unwrap_or(0.0) + posture[i]
        }),
    );
    let (hold, up, swing, follow, down) = (
        0.05 * vary(rng, spread),
        0.30 * vary(rng, spread),
        0.25 * vary(rng, spread),
        0.20 * vary(rng, spread),
        0.45 * vary(rng, spread),
    );
    let through = inside(
        arm,
        &hit_q + &hit_qd * (0.5 * follow * vary(rng, spread * 2.0)),
    );
    let zero = DVector::zeros(dof);
    // One quintic from rest to the hit: it draws the racket back by itself where the hit
    // is fast and near, and never stops at a backswing (stopping there asked the
    // shoulder for twice its torque limit).
    let knots = [
        (0.0, &rest, &zero),
        (hold, &rest, &zero),
        (hold + up + swing, &hit_q, &hit_qd),
        (hold + up + swing + follow, &through, &zero),
        (hold + up + swing + follow + down, &rest, &zero),
    ];
    let (times, positions) = sample(arm, &knots, knots[4].0 + hold, options.rate);
    SyntheticStroke {
        demonstration: Demonstration {
            source: String::new(),
            times,
            positions,
        },
        hit_time: knots[2].0,
        hit_point: hit.point,
        hit_q,
        hit_qd,
    }
}

/// The least joint velocities that move the strings at the hit's velocity, slowed if a
/// joint would pass 80 % of its velocity limit.
fn hit_velocities(arm: &Arm, head: &Frame, hit: &HitState, hit_q: &DVector<f64>) -> DVector<f64> {
    let mut hit_qd = arm
        .joint_velocities(hit_q.as_slice(), head, &hit.velocity)
        .unwrap_or_else(|| DVector::zeros(arm.dof()));
    let worst = arm
        .joints
        .iter()
        .zip(hit_qd.iter())
        .map(|(j, v)| v.abs() / (0.8 * j.velocity))
        .fold(0.0, f64::max);
    if worst > 1.0 {
        hit_qd /= worst;
    }
    hit_qd
}

/// `q` held 0.05 rad inside every joint's range.
fn inside(arm: &Arm, q: DVector<f64>) -> DVector<f64> {
    DVector::from_fn(arm.dof(), |i, _| {
        let j = &arm.joints[i];
        q[i].clamp(j.lower + 0.05, j.upper - 0.05)
    })
}

/// The stroke through `knots` sampled at `rate` Hz up to `end` s, at rest after the
/// last knot.
fn sample(
    arm: &Arm,
    knots: &[(f64, &DVector<f64>, &DVector<f64>)],
    end: f64,
    rate: f64,
) -> (Vec<f64>, DMatrix<f64>) {
    let samples = (end * rate).floor() as usize + 1;
    let mut positions = DMatrix::zeros(arm.dof(), samples);
    let mut times = Vec::with_capacity(samples);
    let rest = knots[knots.len() - 1].1;
    for s in 0..samples {
        let t = s as f64 / rate;
        times.push(t);
        let segment = knots.windows(2).find(|w| t < w[1].0);
        // A quintic between knots inside the ranges can still overshoot one near its
        // limit (the follow-through past a hit at J6's edge): held inside, as the
        // safety layer would hold it.
        let q = match segment {
            Some(w) => inside(arm, quintic(w[0], w[1], t)),
            None => rest.clone(),
        };
        positions.set_column(s, &q);
    }
    (times, positions)
}

/// 1 + `spread`·N(0, 1), clipped.
fn vary(rng: &mut SmallRng, spread: f64) -> f64 {
    1.0 + spread * normal(rng)
}

/// A standard normal draw, clipped at ±2.5 so no stroke is wild.
fn normal(rng: &mut SmallRng) -> f64 {
    let z: f64 = StandardNormal.sample(rng);
    z.clamp(-2.5, 2.5)
}

/// The quintic from (t₀, p₀, v₀, a = 0) to (t₁, p₁, v₁, a = 0) at t.
fn quintic(
    (t0, p0, v0): (f64, &DVector<f64>, &DVector<f64>),
    (t1, p1, v1): (f64, &DVector<f64>, &DVector<f64>),
    t: f64,
) -> DVector<f64> {
    let span = t1 - t0;
    let s = ((t - t0) / span).clamp(0.0, 1.0);
    let (s3, s4, s5) = (s.powi(3), s.powi(4), s.powi(5));
    let h_p0 = 1.0 - 10.0 * s3 + 15.0 * s4 - 6.0 * s5;
    let h_v0 = s - 6.0 * s3 + 8.0 * s4 - 3.0 * s5;
    let h_v1 = -4.0 * s3 + 7.0 * s4 - 3.0 * s5;
    let h_p1 = 10.0 * s3 - 15.0 * s4 + 6.0 * s5;
    p0 * h_p0 + v0 * (span * h_v0) + v1 * (span * h_v1) + p1 * h_p1
}

/// Why a synthetic stroke could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SyntheticError {
    /// The hit point is out of reach.
    #[error(transparent)]
    Unreachable(#[from] Unreachable),
    /// The stroke's ProMP could not be conditioned.
    #[error(transparent)]
    ProMp(#[from] super::promp::ProMpError),
}
