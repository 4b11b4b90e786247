//! `rally promp demos`: synthetic demonstrations for the WAM that aim returns (no
//! kinesthetic recordings exist here; see docs/movement.md). The contact-aware prior
//! works out the racket state that returns each of a sample of the launcher's throws to
//! a target drawn in a rectangle of the opponent's half; each stroke is made through one.

use std::path::PathBuf;

use anyhow::{Context, anyhow};
use rally_core::hitting::{AIMED_COUNT, ContactPrior, aimed_strokes, aimed_targets};
use rally_core::movement::StrokeOptions;
use rally_core::scene::SimConfig;

use super::files;
use rally_program::failure::Failure;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Folder to write `demo_NN.csv` into.
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value = files::DEFAULT_ROBOT)]
    robot: PathBuf,
    /// The scene: its launcher's throws, ball, court, racket and the arm's mount.
    #[arg(long, default_value = "config/sim.toml")]
    sim: PathBuf,
    #[arg(long, default_value_t = AIMED_COUNT)]
    count: usize,
    /// The targets, `x0,y0,x1,y1` on the floor, m [default: the centre of the opponent's
    /// half ± 1.5 m].
    #[arg(
        long,
        value_delimiter = ',',
        num_args = 4,
        allow_negative_numbers = true
    )]
    targets: Option<Vec<f64>>,
    /// The least the returns clear the net by, m.
    #[arg(long, default_value_t = rally_core::hitting::DEMO_CLEARANCE)]
    clearance: f64,
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

pub fn run(args: &Args) -> Result<(), Failure> {
    if args.count == 0 || !(args.clearance.is_finite() && args.clearance >= 0.0) {
        return Err(Failure::BadInput(anyhow!(
            "--count must be ≥ 1 and --clearance finite and ≥ 0"
        )));
    }
    let scene = SimConfig::from_toml(&rally_program::config::read(&args.sim)?)
        .map_err(|e| Failure::BadInput(anyhow!("{}: {e}", args.sim.display())))?;
    let urdf = std::fs::read_to_string(&args.robot)
        .with_context(|| format!("reading the robot {}", args.robot.display()))
        .map_err(Failure::BadInput)?;
    let prior = ContactPrior::of_scene(&scene, &urdf, args.clearance)
        .map_err(|e| Failure::BadInput(anyhow!("{}: {e}", args.robot.display())))?;
    let targets = match args.targets.as_deref() {
        Some(&[x0, y0, x1, y1]) if [x0, y0, x1, y1].iter().all(|v| v.is_finite()) => {
            [x0.min(x1), y0.min(y1), x0.max(x1), y0.max(y1)]
        }
        Some(other) => {
            return Err(Failure::BadInput(anyhow!(
                "--targets {other:?}: want four finite numbers x0,y0,x1,y1"
            )));
        }
        None => aimed_targets(&prior),
    };
    let options = StrokeOptions {
        seed: args.seed,
        ..StrokeOptions::default()
    };
    let (strokes, states) = aimed_strokes(&prior, &scene.launcher, targets, args.count, &options)
        .map_err(|e| Failure::Failed(e.into()))?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))
        .map_err(Failure::failed)?;
    for (k, stroke) in strokes.iter().enumerate() {
        let path = args.out.join(format!("demo_{:02}.csv", k + 1));
        std::fs::write(&path, stroke.demonstration.to_csv())
            .with_context(|| format!("writing {}", path.display()))
            .map_err(Failure::failed)?;
    }
    let tilt = |r: &rally_core::hitting::RacketState| r.normal.z.asin().to_degrees();
    let (lo, hi) = states
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), r| {
            (lo.min(tilt(r)), hi.max(tilt(r)))
        });
    rally_program::outln!(
        "{} strokes into {} returning the launcher's throws to x {:.2}…{:.2}, y {:.2}…{:.2} m \
         (faces tilted up {lo:.0}…{hi:.0}°)",
        strokes.len(),
        args.out.display(),
        targets[0],
        targets[2],
        targets[1],
        targets[3],
    );
    Ok(())
}
