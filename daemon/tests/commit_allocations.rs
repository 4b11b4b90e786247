//! The commit allocates nothing once set up: counted on this thread by the test kit's
//! global allocator.

use nalgebra::Vector3;
use rally_core::ball::Crossing;
use rally_core::hitting::Committer;
use rally_testkit::{Allocations, CountingAllocator};
use rand::SeedableRng;
use rand::rngs::SmallRng;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn a_commit_allocates_nothing() {
    let promp = rally_testkit::fixtures::promp();
    let policy = rally_testkit::fixtures::rff_policy(0.3);
    let mut rng = SmallRng::seed_from_u64(1);
    let mut committer = Committer::new(&promp, 0.52, policy).unwrap();
    let crossing = Crossing {
        time: 0.8,
        position: Vector3::new(0.6, 0.1, 1.1),
        velocity: Vector3::new(-6.0, 0.2, -1.0),
        spin: Vector3::new(0.0, -100.0, 0.0),
    };
    committer
        .commit(&crossing, 0.3, [5.0, 0.0], 1.5, true, &mut rng)
        .unwrap();
    Allocations::start();
    for k in 0..100 {
        let duration = 1.2 + 0.005 * k as f64;
        committer
            .commit(&crossing, 0.3, [5.0, 0.0], duration, true, &mut rng)
            .unwrap();
    }
    let counted = Allocations::stop();
    assert_eq!(
        counted,
        Allocations {
            allocations: 0,
            frees: 0
        },
        "allocations and frees in 100 commits"
    );
}
