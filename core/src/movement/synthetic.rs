//! Synthetic forehand demonstrations for the WAM: no kinesthetic recordings exist here,
//! so strokes are made the way a teacher would move the arm. For hitting points spread
//! over the hitting area, IK gives the joint angles with the racket facing the ball and
//! the Jacobian's pseudo-inverse the joint velocities of a forward racket speed; each
//! stroke then runs rest → backswing → hit → follow-through → rest as quintic segments
//! (continuous in position, velocity and acceleration), with the small variations in
//! timing, amplitude and posture a human adds.

use nalgebra::{DMatrix, DVector, Matrix6, Point3, Vector6};
use rand::rngs::SmallRng;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};

use super::demonstration::Demonstration;
use crate::robot::{Arm, Frame, HittingArea, IkOptions};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StrokeOptions {
    /// Demonstrations, on a √count × √count grid over the area (rounded up).
    pub count: usize,
    /// Samples per second.
    pub rate: f64,
    /// Forward (+x) racket-head speed at the hit, m/s.
    pub hit_speed: f64,
    /// Relative spread (1σ) of durations and speeds; amplitudes get twice it.
    pub variation: f64,
    pub seed: u64,
}

impl Default for StrokeOptions {
    fn default() -> Self {
        Self {
            count: 25,
            rate: 500.0,
            hit_speed: 3.0,
            variation: 0.05,
            seed: 1,
        }
    }
}

/// A stroke and its ground truth.
#[derive(Clone, Debug, PartialEq)]
pub struct SyntheticStroke {
    pub demonstration: Demonstration,
    pub hit_time: f64,
    pub hit_point: Point3<f64>,
    pub hit_q: DVector<f64>,
    pub hit_qd: DVector<f64>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("no racket pose facing the ball at ({x:.3}, {y:.3}, {z:.3}) is within reach")]
pub struct Unreachable {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// Where IK starts for the area's centre: the arm reaching forward, elbow bent. From it
/// IK finds the one configuration every stroke then shares.
const IK_SEED: [f64; 7] = [0.0, 0.8, 0.0, 1.6, 0.0, 0.0, 0.0];

pub fn synthetic_strokes(
    arm: &Arm,
    head: &Frame,
    area: &HittingArea,
    options: &StrokeOptions,
) -> Result<Vec<SyntheticStroke>, Unreachable> {
    let mut rng = SmallRng::seed_from_u64(options.seed);
    let side = (options.count as f64).sqrt().ceil() as usize;
    let points: Vec<Point3<f64>> = (0..options.count)
        .map(|k| {
            let (row, column) = (k / side, k % side);
            let mut jitter = || rng.random_range(-0.1..0.1) / side as f64;
            let u = (column as f64 + 0.5) / side as f64 + jitter();
            let v = (row as f64 + 0.5) / side as f64 + jitter();
            area.point(u.clamp(0.0, 1.0), v.clamp(0.0, 1.0))
        })
        .collect();
    // One arm configuration for every stroke (a redundant arm has many): solve from the
    // area's centre outwards, each point seeded by its nearest solved neighbour and
    // taking the solution nearest that seed.
    let centre = area.point(0.5, 0.5);
    let unreachable = |p: &Point3<f64>| Unreachable {
        x: p.x,
        y: p.y,
        z: p.z,
    };
    let rest = &IK_SEED[..arm.dof().min(7)];
    // A hit posture 0.1 rad inside every range leaves the swing through it room.
    let ik = IkOptions {
        limit_margin: 0.1,
        ..IkOptions::default()
    };
    let (_, reference) = area
        .reach(arm, head, &centre, rest, &ik)
        .ok_or_else(|| unreachable(&centre))?;
    let mut order: Vec<usize> = (0..points.len()).collect();
    order.sort_by(|&a, &b| {
        (points[a] - centre)
            .norm()
            .total_cmp(&(points[b] - centre).norm())
    });
    let mut solved: Vec<(Point3<f64>, DVector<f64>)> = vec![(centre, reference.q)];
    let mut postures = vec![DVector::zeros(0); points.len()];
    // A solution more than this far (rad, any joint) from its neighbour's is another
    // configuration: the point moves a tenth of the way to the centre and tries again.
    const SAME_CONFIGURATION: f64 = 1.0;
    let mut points = points;
    for k in order {
        let mut point = points[k];
        let mut found = None;
        for _ in 0..8 {
            let seed = solved
                .iter()
                .min_by(|a, b| (a.0 - point).norm().total_cmp(&(b.0 - point).norm()))
                .map(|(_, q)| q.clone())
                .expect("the centre is solved");
            let near = |q: &DVector<f64>| (q - &seed).amax() < SAME_CONFIGURATION;
            let solution = area
                .reach(arm, head, &point, seed.as_slice(), &ik)
                .or_else(|| area.reach(arm, head, &point, solved[0].1.as_slice(), &ik))
                .map(|(_, s)| s)
                .filter(|s| near(&s.q));
            if let Some(solution) = solution {
                found = Some(solution);
                break;
            }
            point = centre + (point - centre) * 0.9;
        }
        let solution = found.ok_or_else(|| unreachable(&points[k]))?;
        points[k] = point;
        solved.push((point, solution.q.clone()));
        postures[k] = solution.q;
    }
    let strokes = points
        .into_iter()
        .zip(postures)
        .map(|(point, q)| stroke(arm, head, point, q, options, &mut rng))
        .collect();
    Ok(strokes)
}

fn stroke(
    arm: &Arm,
    head: &Frame,
    point: Point3<f64>,
    hit_q: DVector<f64>,
    options: &StrokeOptions,
    rng: &mut SmallRng,
) -> SyntheticStroke {
    let dof = arm.dof();
    let spread = options.variation;
    // Joint velocities of the racket moving forward without turning, slowed if a joint
    // would pass its limit.
    let speed = options.hit_speed * vary(rng, spread);
    let jacobian = arm.jacobian(hit_q.as_slice(), head);
    let twist = Vector6::new(speed, 0.0, 0.0, 0.0, 0.0, 0.0);
    let gram: Matrix6<f64> = &jacobian * jacobian.transpose() + Matrix6::identity() * 1e-6;
    let mut hit_qd = match gram.cholesky() {
        Some(c) => jacobian.transpose() * c.solve(&twist),
        None => DVector::zeros(dof),
    };
    let worst = arm
        .joints
        .iter()
        .zip(hit_qd.iter())
        .map(|(j, v)| v.abs() / (0.8 * j.velocity))
        .fold(0.0, f64::max);
    if worst > 1.0 {
        hit_qd /= worst;
    }
    let within = |q: DVector<f64>| {
        DVector::from_fn(dof, |i, _| {
            let j = &arm.joints[i];
            q[i].clamp(j.lower + 0.05, j.upper - 0.05)
        })
    };
    // The posture at rest varies by about 1° per joint.
    let posture: Vec<f64> = (0..dof).map(|_| 0.02 * normal(rng)).collect();
    let rest = within(DVector::from_fn(dof, |i, _| {
        crate::robot::REST.get(i).copied().unwrap_or(0.0) + posture[i]
    }));
    let (hold, up, swing, follow, down) = (
        0.05 * vary(rng, spread),
        0.30 * vary(rng, spread),
        0.25 * vary(rng, spread),
        0.20 * vary(rng, spread),
        0.45 * vary(rng, spread),
    );
    let back = within(&hit_q - &hit_qd * (0.5 * swing * vary(rng, spread * 2.0)));
    let through = within(&hit_q + &hit_qd * (0.5 * follow * vary(rng, spread * 2.0)));
    let zero = DVector::zeros(dof);
    let knots = [
        (0.0, &rest, &zero),
        (hold, &rest, &zero),
        (hold + up, &back, &zero),
        (hold + up + swing, &hit_q, &hit_qd),
        (hold + up + swing + follow, &through, &zero),
        (hold + up + swing + follow + down, &rest, &zero),
    ];
    let end = knots[5].0 + hold;
    let samples = (end * options.rate).floor() as usize + 1;
    let mut positions = DMatrix::zeros(dof, samples);
    let mut times = Vec::with_capacity(samples);
    for s in 0..samples {
        let t = s as f64 / options.rate;
        times.push(t);
        let segment = knots.windows(2).find(|w| t < w[1].0);
        let q = match segment {
            Some(w) => quintic(w[0], w[1], t),
            None => rest.clone(),
        };
        positions.set_column(s, &q);
    }
    SyntheticStroke {
        demonstration: Demonstration {
            source: String::new(),
            times,
            positions,
        },
        hit_time: knots[3].0,
        hit_point: point,
        hit_q,
        hit_qd,
    }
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

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SyntheticError {
    #[error(transparent)]
    Unreachable(#[from] Unreachable),
    #[error(transparent)]
    ProMp(#[from] super::promp::ProMpError),
}

/// The ProMP of the default synthetic strokes on `arm` over the WAM's hitting area (what
/// `rally promp fit --demos config/demos` writes to config/promp.json, hit phase aside).
pub fn synthetic_promp(arm: &Arm, head: &Frame) -> Result<super::promp::ProMp, SyntheticError> {
    let strokes = synthetic_strokes(arm, head, &HittingArea::wam(), &StrokeOptions::default())?;
    let demos: Vec<Demonstration> = strokes.into_iter().map(|s| s.demonstration).collect();
    Ok(super::promp::ProMp::fit(
        &demos,
        arm.joint_ranges(),
        &super::promp::FitOptions::default(),
    )?)
}
