//! The commit rallyd makes in one tick: predict the crossing (with covariance) from the
//! EKF's estimate, evaluate an 800-feature policy on s = [x_b; ẋ_b; T], sample θ, map it
//! to ρ, condition the ProMP. Criterion gives the typical time; the 99th percentile, the
//! bar (< 250 µs), comes from 20 000 timed commits in an hdrhistogram.
//! `cargo bench -p rally-benches --bench commit`; with `RALLY_BENCH_OUT=DIR` the
//! percentiles also go to DIR/commit.json (benches/run-all reads them).

use std::hint::black_box;
use std::time::Instant;

use criterion::{Criterion, criterion_group, criterion_main};
use rally_benches::latencies::{Latencies, histogram};
use rally_benches::{estimate_ahead, tracked_throw};
use rally_core::estimation::{CrossingPredictor, EstimatorConfig};
use rally_core::hitting::Committer;
use rand::SeedableRng;
use rand::rngs::SmallRng;

fn committer() -> Committer {
    let promp = rally_testkit::fixtures::promp();
    let policy = rally_testkit::fixtures::rff_policy(0.3);
    Committer::new(&promp, 0.52, policy).expect("the policy fits")
}

fn commit(c: &mut Criterion) {
    let config = EstimatorConfig::rally();
    let predictor = CrossingPredictor::new(&config);
    let tracked = tracked_throw(1);
    let estimate = estimate_ahead(&tracked, 0.3);
    let plane = tracked.crossing.position.x;
    let mut committer = committer();
    let mut rng = SmallRng::seed_from_u64(2);
    let mut once = || {
        let prediction = predictor
            .hitting(black_box(&estimate), plane)
            .expect("ahead of the plane");
        let horizon = prediction.crossing.time - estimate.t;
        let weights = committer
            .commit(
                &prediction.crossing,
                horizon,
                [5.0, 0.0],
                1.2,
                true,
                &mut rng,
            )
            .expect("commits");
        black_box(weights[0])
    };
    let mut histogram = histogram();
    for _ in 0..1000 {
        once();
    }
    for _ in 0..20_000 {
        let start = Instant::now();
        once();
        histogram
            .record(start.elapsed().as_nanos() as u64)
            .expect("in range");
    }
    let l = Latencies::of(&histogram);
    println!(
        "commit (prediction + 800-feature policy + ρ + conditioning), {} runs: p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs",
        l.samples, l.p50_us, l.p99_us, l.p999_us, l.max_us
    );
    if let Some(dir) = std::env::var_os("RALLY_BENCH_OUT") {
        let path = std::path::Path::new(&dir).join("commit.json");
        let json = serde_json::to_string(&l).expect("serialisable");
        std::fs::write(&path, json).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    }
    c.bench_function(
        "commit: prediction + 800-feature policy + ρ + conditioning",
        |b| b.iter(&mut once),
    );
}

criterion_group!(benches, commit);
criterion_main!(benches);
