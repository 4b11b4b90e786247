//! `rally demo`: the whole simulated stack, end to end — once it exists. Today rally has
//! its first half of the loop, ball estimation; the demo shows that part honestly and
//! says what is not there yet.

use rally_core::ball::{FlightModel, ThrowDistribution};
use rally_core::estimation::evaluation::{Scoring, score_throw, simulate_tracked_throw};
use rally_core::estimation::{BallFilter, CrossingPredictor, EstimatorConfig};
use rally_core::tracking::TrackerNoise;
use rand::{SeedableRng, rngs::StdRng};

use crate::failure::Failure;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Number of balls to throw.
    #[arg(long, default_value_t = 10)]
    throws: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

pub fn run(args: &Args) -> Result<(), Failure> {
    println!("rally demo — what exists today: simulated throws, a noisy 120 Hz tracker, and the");
    println!("EKF predicting where each ball crosses the hitting plane 0.3 s before it does.\n");
    let config = EstimatorConfig::rally();
    let model = FlightModel::new(config.gravity);
    let distribution = ThrowDistribution::default();
    let noise = TrackerNoise::default();
    let predictor = CrossingPredictor::new(&config);
    let scoring = Scoring {
        plane_x: distribution.plane_x,
        horizon: 0.3,
        divergence_after: None,
    };
    let mut filter = BallFilter::new(&config);
    let mut rng = StdRng::seed_from_u64(args.seed);
    println!(
        "{:>5} {:>10} {:>10} {:>10} {:>11} {:>11}",
        "ball", "true y m", "true z m", "err y mm", "err z mm", "err t ms"
    );
    let (mut sum_y, mut sum_z, mut n) = (0.0, 0.0, 0);
    for ball in 1..=args.throws {
        let tracked = simulate_tracked_throw(&model, 0.11, &distribution, &noise, &mut rng);
        let score = score_throw(&mut filter, &predictor, &tracked, &scoring);
        let c = tracked.crossing.position;
        match score.error {
            Some(e) => {
                println!(
                    "{ball:>5} {:>10.3} {:>10.3} {:>10.2} {:>11.2} {:>11.2}",
                    c.y,
                    c.z,
                    e.y * 1e3,
                    e.z * 1e3,
                    e.x * 1e3
                );
                sum_y += e.y.abs();
                sum_z += e.z.abs();
                n += 1;
            }
            None => println!("{ball:>5} {:>10.3} {:>10.3}   no prediction", c.y, c.z),
        }
    }
    if n > 0 {
        println!(
            "\nmean absolute error 0.3 s ahead over {n} balls: y {:.2} mm, z {:.2} mm",
            sum_y / n as f64 * 1e3,
            sum_z / n as f64 * 1e3
        );
    }
    println!("\nNot there yet: the WAM model and its ProMP hitting movements, the rapier3d sim");
    println!("backend, the rallyd control daemon, the tracker feed over iceoryx2, and the learned");
    println!("hitting policy. Until they land, no ball is hit and no process is started.");
    Ok(())
}
