//! `rally promp demos`: synthetic forehand demonstrations for the WAM (no kinesthetic
//! recordings exist here; see docs/movement.md).

use std::path::PathBuf;

use anyhow::{Context, anyhow};
use rally_core::movement::{StrokeOptions, synthetic_strokes};
use rally_core::robot::HittingArea;

use super::files;
use rally_cli::failure::Failure;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Folder to write `demo_NN.csv` into.
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value = files::DEFAULT_ROBOT)]
    robot: PathBuf,
    #[arg(long, default_value_t = 25)]
    count: usize,
    /// Forward racket speed at the hit, m/s.
    #[arg(long, default_value_t = 3.0)]
    hit_speed: f64,
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

pub fn run(args: &Args) -> Result<(), Failure> {
    if args.count == 0 || !(args.hit_speed > 0.0 && args.hit_speed.is_finite()) {
        return Err(Failure::BadInput(anyhow!(
            "--count must be ≥ 1 and --hit-speed finite and > 0"
        )));
    }
    let (arm, head) = files::robot(&args.robot)?;
    let options = StrokeOptions {
        count: args.count,
        hit_speed: args.hit_speed,
        seed: args.seed,
        ..StrokeOptions::default()
    };
    let area = HittingArea::wam();
    let strokes =
        synthetic_strokes(&arm, &head, &area, &options).map_err(|e| Failure::Failed(e.into()))?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))
        .map_err(Failure::Failed)?;
    for (k, stroke) in strokes.iter().enumerate() {
        let path = args.out.join(format!("demo_{:02}.csv", k + 1));
        std::fs::write(&path, stroke.demonstration.to_csv())
            .with_context(|| format!("writing {}", path.display()))
            .map_err(Failure::Failed)?;
    }
    rally_cli::outln!(
        "{} strokes into {} (hits at y {:.2}…{:.2} m, z {:.2}…{:.2} m on x = {} m)",
        strokes.len(),
        args.out.display(),
        area.centre.0 - area.size.0 / 2.0,
        area.centre.0 + area.size.0 / 2.0,
        area.centre.1 - area.size.1 / 2.0,
        area.centre.1 + area.size.1 / 2.0,
        area.plane_x
    );
    Ok(())
}
