//! The simulated world's speed: one 2 ms control period (two 1 ms physics steps of eight
//! substeps each) with the WAM swinging and a ball in flight. Lockstep runs 10× real
//! time or faster if this stays under 200 µs. `cargo bench -p rally-benches --bench sim`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use rally_core::scene::SimConfig;
use rally_sim::world::World;

fn control_period(c: &mut Criterion) {
    let mut world = World::new(
        include_str!("../../config/wam7.urdf"),
        SimConfig::default(),
        1,
    )
    .expect("the world builds");
    let throw = world.random_throw();
    world.launch(&throw);
    let rest: [f64; 7] = std::array::from_fn(|i| world.config.arm.rest[i]);
    let mut s = 0u64;
    c.bench_function("sim one 2 ms control period (arm + ball)", |b| {
        b.iter(|| {
            s += 1;
            let mut q = rest;
            q[0] += 0.3 * (s as f64 * 0.004).sin();
            world.drive(&q, &[0.0; 7]);
            world.step_period();
            if s.is_multiple_of(400) {
                let throw = world.random_throw();
                world.launch(&throw);
            }
            black_box(world.time())
        })
    });
}

criterion_group!(benches, control_period);
criterion_main!(benches);
