//! Movement hot paths on the ProMP learnt from the 49 aimed synthetic WAM strokes (7 joints ×
//! 20 bases): conditioning on the hit for the commit (mean only, and with the
//! covariance), and one 500 Hz setpoint. `cargo bench -p rally-benches --bench movement`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use rally_core::movement::{FitOptions, ProMp, ViaPointConditioner};

/// A stroke's hit: q and q̇.
type Hit = (Vec<f64>, Vec<f64>);

fn model() -> (ProMp, Vec<Hit>) {
    let strokes = rally_testkit::fixtures::aimed_strokes();
    let (arm, _) = rally_testkit::fixtures::arm();
    let demos: Vec<_> = strokes.iter().map(|s| s.demonstration.clone()).collect();
    let promp = ProMp::fit(&demos, arm.joint_ranges(), &FitOptions::default()).expect("a ProMP");
    let hits = strokes
        .iter()
        .map(|s| {
            (
                s.hit_q.iter().copied().collect(),
                s.hit_qd.iter().copied().collect(),
            )
        })
        .collect();
    (promp, hits)
}

fn conditioning(c: &mut Criterion) {
    let (promp, hits) = model();
    let phase = 0.52;
    let mut conditioner = ViaPointConditioner::new(&promp, phase);
    let mut weights = vec![0.0; promp.mean.len()];
    let (q, qd) = &hits[7];
    c.bench_function(
        "promp condition on the hit, mean only (7 × 20 bases)",
        |b| {
            b.iter(|| {
                conditioner
                    .condition_mean(
                        black_box(q),
                        black_box(qd),
                        black_box(1.1),
                        0.0,
                        &mut weights,
                    )
                    .expect("conditions");
                black_box(weights[0])
            })
        },
    );
    c.bench_function("promp condition on the hit, with covariance", |b| {
        b.iter(|| {
            let conditioned = conditioner
                .condition(&promp, black_box(q), black_box(qd), black_box(1.1), 0.0)
                .expect("conditions");
            black_box(conditioned.covariance[(0, 0)])
        })
    });
    c.bench_function("promp precompute the conditioner for a phase", |b| {
        b.iter(|| black_box(ViaPointConditioner::new(&promp, black_box(phase))))
    });
}

fn setpoint(c: &mut Criterion) {
    let (promp, _) = model();
    let mut trajectory = promp.trajectory(&promp.mean, 1.1);
    let (mut q, mut qd, mut qdd) = ([0.0; 7], [0.0; 7], [0.0; 7]);
    let mut t = 0.0;
    c.bench_function("promp one 500 Hz setpoint (q, q̇, q̈ of 7 joints)", |b| {
        b.iter(|| {
            t = (t + 0.002) % 1.1;
            trajectory.setpoint(black_box(t), &mut q, &mut qd, &mut qdd);
            black_box(q[0] + qd[0] + qdd[0])
        })
    });
}

criterion_group!(benches, conditioning, setpoint);
criterion_main!(benches);
