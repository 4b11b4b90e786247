//! The safety layer on one 500 Hz setpoint: finiteness, the joint ranges less the margin,
//! the velocity limits from one tick to the next. `cargo bench -p rally-benches --bench safety`

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use rally_core::robot::Arm;
use rallyd::config::RallydConfig;
use rallyd::safety::Safety;

fn filter(c: &mut Criterion) {
    let arm =
        Arm::from_urdf(include_str!("../../config/wam7.urdf"), "racket_head").expect("the URDF");
    let config = RallydConfig::default();
    let mut safety = Safety::new(
        &arm,
        config.control.limit_margin,
        &config.control.acceleration_limits,
        config.control.period,
    );
    let mut rest = [0.0; 7];
    rest.copy_from_slice(&config.control.rest);
    safety.reset(&rest);
    let mut tick = 0u64;
    c.bench_function(
        "safety filter one setpoint (q, q̇, q̈ of 7 joints)",
        |b| {
            b.iter(|| {
                // A setpoint moving away from the last, as in a swing.
                tick += 1;
                let offset = (tick % 100) as f64 * 1e-3;
                let mut q = rest.map(|v| v + offset);
                let (mut qd, mut qdd) = ([0.5; 7], [3.0; 7]);
                let _ = black_box(safety.filter(&mut q, &mut qd, &mut qdd));
                black_box(q[0])
            })
        },
    );
}

criterion_group!(benches, filter);
criterion_main!(benches);
