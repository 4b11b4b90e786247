//! The policy at the commit: random Fourier features of s = [x_b; ẋ_b; T] (eq. 2.5) and
//! the mean Mᵀφ and a sample of θ (14 meta-parameters), for the toy's 50 features and the
//! robot task's 800. `cargo bench -p rally-benches --bench policy`

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::DVector;
use rally_core::hitting::CONTEXT_DIM;
use rally_core::policy::{Features, GaussianPolicy, RandomFourierFeatures};
use rand::SeedableRng;
use rand::rngs::SmallRng;

fn evaluation(c: &mut Criterion) {
    let mut rng = SmallRng::seed_from_u64(3);
    let context = [0.6, 0.1, 1.1, -4.0, 0.2, 1.5, 0.55];
    for count in [50, 800] {
        let rff = RandomFourierFeatures::new(count, CONTEXT_DIM, 1.0, &mut rng);
        let policy = GaussianPolicy::contextual(
            Features::RandomFourier(rff),
            &DVector::zeros(14),
            &DVector::from_element(14, 0.3),
        );
        let mut phi = vec![0.0; policy.feature_count()];
        let mut theta = [0.0; 14];
        c.bench_function(
            &format!("policy {count} features: φ(s) and the mean"),
            |b| {
                b.iter(|| {
                    policy.features().evaluate(black_box(&context), &mut phi);
                    policy.mean(&phi, &mut theta);
                    black_box(theta[0])
                })
            },
        );
        c.bench_function(
            &format!("policy {count} features: φ(s) and a sample"),
            |b| {
                b.iter(|| {
                    policy.features().evaluate(black_box(&context), &mut phi);
                    policy.sample(&phi, &mut rng, &mut theta);
                    black_box(theta[0])
                })
            },
        );
    }
}

criterion_group!(benches, evaluation);
criterion_main!(benches);
