//! The safety layer on one 500 Hz setpoint: finiteness, the joint ranges less the margin,
//! the velocity, acceleration and jerk limits from one tick to the next — passing a plan
//! that keeps to them, and following one that does not.
//! `cargo bench -p rally-benches --bench safety`

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use rallyd::config::RallydConfig;
use rallyd::safety::{Limits, Safety};

fn filter(c: &mut Criterion) {
    let (arm, _) = rally_testkit::fixtures::arm();
    let config = RallydConfig::default();
    let k = &config.control;
    let limits = Limits::of(&arm, k.limit_margin, &k.acceleration_limits, &k.jerk_limits);
    let rest: [f64; 7] = std::array::from_fn(|j| k.rest[j]);
    let mut safety = Safety::new(limits, k.period, &rest, &arm, k.stop_torque_share);
    let (w, dt) = (std::f64::consts::TAU, k.period);
    let mut tick = 0u64;
    // A 1 Hz, 0.1 rad stroke: within the limits, passed unchanged.
    c.bench_function(
        "safety filter one setpoint, passing a stroke (7 joints)",
        |b| {
            b.iter(|| {
                tick += 1;
                let t = tick as f64 * dt;
                let mut q = rest.map(|v| v + 0.1 * (w * t).sin());
                let mut qd = [0.1 * w * (w * t).cos(); 7];
                let mut qdd = [-0.1 * w * w * (w * t).sin(); 7];
                let _ = black_box(safety.filter(&mut q, &mut qd, &mut qdd));
                black_box(q[0])
            })
        },
    );
    // Jumps of 0.5 rad every 200 ticks: followed within the limits.
    c.bench_function(
        "safety filter one setpoint, following jumps (7 joints)",
        |b| {
            b.iter(|| {
                tick += 1;
                let offset = if (tick / 200).is_multiple_of(2) {
                    0.0
                } else {
                    0.5
                };
                let mut q = rest.map(|v| v + offset);
                let (mut qd, mut qdd) = ([0.0; 7], [0.0; 7]);
                let _ = black_box(safety.filter(&mut q, &mut qd, &mut qdd));
                black_box(q[0])
            })
        },
    );
}

criterion_group!(benches, filter);
criterion_main!(benches);
