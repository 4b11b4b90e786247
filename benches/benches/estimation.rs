//! Ball estimation hot paths: one EKF step, a crossing prediction with covariance, a
//! batch fit. `cargo bench -p rally-benches --bench estimation`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use rally_benches::{estimate_ahead, tracked_throw};
use rally_core::estimation::batch::{FitProblem, Sample, fit};
use rally_core::estimation::ekf::Ekf;
use rally_core::estimation::filter::{BallProcess, PositionMeasurement};
use rally_core::estimation::window::{WINDOW_CAPACITY, Window};
use rally_core::estimation::{CrossingPredictor, EstimatorConfig};

fn ekf_step(c: &mut Criterion) {
    let config = EstimatorConfig::rally();
    let tracked = tracked_throw(1);
    let estimate = estimate_ahead(&tracked, 0.3);
    let next = tracked
        .observations
        .iter()
        .find(|o| o.t > estimate.t)
        .expect("a next observation");
    let process = BallProcess {
        model: config.flight_model(),
        noise_density: config.process_noise_density(),
        max_step: config.prediction.step,
    };
    let measurement = PositionMeasurement {
        variance: config.measurement_variance(),
    };
    let ekf = Ekf::new(estimate.x, estimate.p);
    let dt = next.t - estimate.t;
    c.bench_function("ekf predict+update (7-state ball, 120 Hz step)", |b| {
        b.iter(|| {
            let mut ekf = black_box(ekf);
            ekf.predict(&process, black_box(dt));
            let innovation = ekf
                .innovation(&measurement, &next.position)
                .expect("S is PD");
            ekf.update(&innovation);
            ekf
        })
    });
    c.bench_function("ekf predict only", |b| {
        b.iter(|| {
            let mut ekf = black_box(ekf);
            ekf.predict(&process, black_box(dt));
            ekf
        })
    });
    c.bench_function("rk4 step with transition", |b| {
        b.iter(|| {
            process
                .model
                .step_with_transition(black_box(&ekf.x), black_box(dt))
        })
    });
}

fn crossing(c: &mut Criterion) {
    let config = EstimatorConfig::rally();
    let predictor = CrossingPredictor::new(&config);
    let tracked = tracked_throw(2);
    for ahead in [0.3, 0.6] {
        let estimate = estimate_ahead(&tracked, ahead);
        c.bench_function(
            &format!("crossing prediction with covariance, {ahead} s ahead"),
            |b| {
                b.iter(|| {
                    predictor
                        .hitting(black_box(&estimate), 0.0)
                        .expect("crosses")
                })
            },
        );
    }
}

fn batch(c: &mut Criterion) {
    let config = EstimatorConfig::rally();
    let problem = FitProblem::new(&config);
    let tracked = tracked_throw(3);
    let estimate = estimate_ahead(&tracked, 0.3);
    let mut window: Window<Sample, WINDOW_CAPACITY> = Window::default();
    for o in tracked.observations.iter().filter(|o| o.t <= estimate.t) {
        window.push(Sample::from(*o));
    }
    let n = window.len();
    c.bench_function(&format!("batch fit, warm start, {n} observations"), |b| {
        b.iter(|| fit(&problem, &mut black_box(window.clone()), Some(estimate.x)).expect("fits"))
    });
    c.bench_function(&format!("batch fit, cold start, {n} observations"), |b| {
        b.iter(|| fit(&problem, &mut black_box(window.clone()), None).expect("fits"))
    });
}

criterion_group!(benches, ekf_step, crossing, batch);
criterion_main!(benches);
