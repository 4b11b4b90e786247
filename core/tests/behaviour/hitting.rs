//! The commit of the hitting task against its defining properties, on the ProMP of the
//! synthetic strokes.

use nalgebra::{DVector, Vector3};
use rally_core::ball::Crossing;
use rally_core::hitting::{
    CONTEXT_DIM, Committer, MetaParameterBounds, WIDTH, context, meta_parameters,
};
use rally_core::hitting::{ContactPrior, aimed_promp};
use rally_core::movement::{ProMp, ViaPointConditioner};
use rally_core::policy::{Features, GaussianPolicy, RandomFourierFeatures};
use rand::SeedableRng;
use rand::rngs::SmallRng;

fn promp() -> ProMp {
    let scene = rally_core::scene::SimConfig::default();
    let prior = ContactPrior::of_scene(
        &scene,
        include_str!("../../../config/wam7.urdf"),
        rally_core::hitting::DEMO_CLEARANCE,
    )
    .unwrap();
    aimed_promp(&prior, &scene.launcher).unwrap()
}

fn policy(features: usize, sigma: f64) -> GaussianPolicy {
    let mut rng = SmallRng::seed_from_u64(3);
    let rff = RandomFourierFeatures::new(features, CONTEXT_DIM, 1.0, &mut rng);
    GaussianPolicy::contextual(
        Features::RandomFourier(rff),
        &DVector::zeros(14),
        &DVector::from_element(14, sigma),
    )
}

fn crossing() -> Crossing {
    Crossing {
        time: 0.8,
        position: Vector3::new(0.6, 0.1, 1.1),
        velocity: Vector3::new(-6.0, 0.2, -1.0),
        spin: Vector3::new(0.0, -120.0, 5.0),
    }
}

/// θ = 0 puts ρ mid-interval, which is the ProMP's own mean at the hit wherever no
/// joint range clips the interval; and conditioning on the ProMP's own mean leaves the
/// weights as they were.
#[test]
fn a_zero_policy_commits_to_the_promps_own_mean() {
    let promp = promp();
    let phase = 0.52;
    let mut committer = Committer::new(&promp, phase, policy(50, 1.0)).unwrap();
    let mut rng = SmallRng::seed_from_u64(1);
    let duration = promp.duration;
    committer
        .commit(&crossing(), 0.3, [4.0, -0.5], duration, false, &mut rng)
        .unwrap();
    assert_eq!(
        committer.context[6..],
        [0.3, 4.0, -0.5, 0.0, -120.0, 5.0],
        "s ends with T, τ_des and the spin"
    );
    let at = promp.distribution(phase, duration);
    let mean: Vec<f64> = at.q.iter().chain(at.qd.iter()).copied().collect();
    let bounds = committer.bounds();
    let mut unclipped = 0;
    for (i, m) in mean.iter().enumerate() {
        let centred = (0.5 * (bounds.min[i] + bounds.max[i]) - m).abs() < 1e-9;
        if centred {
            assert!((committer.rho[i] - m).abs() < 1e-9, "ρ{i}");
            unclipped += 1;
        }
    }
    assert!(
        unclipped >= 10,
        "only {unclipped} of 14 intervals unclipped"
    );
    let mut conditioner = ViaPointConditioner::new(&promp, phase);
    let mut weights = vec![0.0; promp.mean.len()];
    conditioner
        .condition_mean(&mean[..7], &mean[7..], duration, 0.0, &mut weights)
        .unwrap();
    assert!((DVector::from_vec(weights) - &promp.mean).amax() < 1e-8);
}

/// ρ always lies inside ±`WIDTH` σ of the ProMP at the hit (and the joint ranges),
/// reaching the bounds only as θ → ±∞.
#[test]
fn meta_parameters_stay_within_their_width() {
    let promp = promp();
    let conditioner = ViaPointConditioner::new(&promp, 0.52);
    let mut bounds = MetaParameterBounds::new(7);
    bounds.update(&conditioner, 1.2);
    let at = promp.distribution(0.52, 1.2);
    let mut rho = vec![0.0; 14];
    for theta in [-50.0, -2.0, 0.3, 4.0, 50.0] {
        meta_parameters(&[theta; 14], &bounds, &mut rho);
        for j in 0..7 {
            let (sd_q, sd_qd) = (
                at.covariance[(j, j)].sqrt(),
                at.covariance[(7 + j, 7 + j)].sqrt(),
            );
            assert!((rho[j] - at.q[j]).abs() <= WIDTH * sd_q + 1e-9);
            assert!((rho[7 + j] - at.qd[j]).abs() <= WIDTH * sd_qd + 1e-9);
        }
    }
    meta_parameters(&[50.0; 14], &bounds, &mut rho);
    assert!(
        rho.iter()
            .zip(&bounds.max)
            .all(|(r, m)| (r - m).abs() < 1e-9)
    );
}

/// The ProMP of `weights` over `duration` is at ρ = [q; q̇] at the hit phase.
fn passes_through_rho(
    promp: &ProMp,
    weights: &DVector<f64>,
    phase: f64,
    duration: f64,
    rho: &[f64],
) {
    let mut trajectory = promp.trajectory(weights, duration);
    let (mut q, mut qd, mut qdd) = ([0.0; 7], [0.0; 7], [0.0; 7]);
    trajectory.setpoint(phase * duration, &mut q, &mut qd, &mut qdd);
    for j in 0..7 {
        assert!((q[j] - rho[j]).abs() < 1e-9);
        assert!((qd[j] - rho[7 + j]).abs() < 1e-9);
    }
}

/// A sampled θ gives a ProMP that passes through its ρ at the hit.
#[test]
fn a_sampled_commit_passes_through_its_meta_parameters() {
    let promp = promp();
    let phase = 0.52;
    let mut committer = Committer::new(&promp, phase, policy(100, 0.5)).unwrap();
    let mut rng = SmallRng::seed_from_u64(2);
    let duration = 1.4;
    let weights = DVector::from_column_slice(
        committer
            .commit(&crossing(), 0.3, [5.0, 0.0], duration, true, &mut rng)
            .unwrap(),
    );
    passes_through_rho(&promp, &weights, phase, duration, &committer.rho);
}

/// A re-aim at a moved crossing keeps the commit's exploration (θ less the policy's mean
/// at the state aimed at is the same draw), aims with the new state, and its stroke passes
/// through its new ρ at the hit.
#[test]
fn a_reaim_keeps_the_draw_and_passes_through_its_new_meta_parameters() {
    let promp = promp();
    let phase = 0.52;
    let mut policy = policy(100, 0.5);
    let omega = policy.parameters();
    let varied = DVector::from_fn(omega.len(), |i, _| omega[i] + 0.3 * (0.7 * i as f64).sin());
    policy.set_parameters(varied.as_slice()).unwrap();
    let mut committer = Committer::new(&promp, phase, policy.clone()).unwrap();
    let mut rng = SmallRng::seed_from_u64(2);
    let target = [5.0, 0.0];
    committer
        .commit(&crossing(), 0.3, target, 1.4, true, &mut rng)
        .unwrap();
    let committed = committer.theta.clone();
    let drawn = |committer: &Committer| -> Vec<f64> {
        let mean = policy.mean_of(&committer.context);
        committer
            .theta
            .iter()
            .zip(&mean)
            .map(|(t, m)| t - m)
            .collect()
    };
    let draw = drawn(&committer);
    let mut moved = crossing();
    moved.position.y += 0.05;
    moved.time += 0.01;
    let duration = 1.42;
    let weights =
        DVector::from_column_slice(committer.reaim(&moved, 0.31, target, duration).unwrap());
    assert_eq!(committer.context, context(&moved, 0.31, target));
    for (before, after) in draw.iter().zip(drawn(&committer)) {
        assert!((before - after).abs() < 1e-12, "{before} vs {after}");
    }
    assert!(
        committed
            .iter()
            .zip(&committer.theta)
            .any(|(a, b)| (a - b).abs() > 1e-6)
    );
    passes_through_rho(&promp, &weights, phase, duration, &committer.rho);
}

#[test]
fn policies_of_the_wrong_shape_are_refused() {
    let promp = promp();
    let wrong = GaussianPolicy::episodic(&DVector::zeros(5), &DVector::from_element(5, 1.0));
    let err = Committer::new(&promp, 0.5, wrong).err().expect("refused");
    assert!(err.to_string().contains("14"), "{err}");
}
