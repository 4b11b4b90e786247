//! `rally promp fit`: a ProMP from a folder of demonstrations.

use std::path::PathBuf;

use anyhow::anyhow;
use rally_core::movement::{FitOptions, ProMp};
use rally_core::robot::HittingArea;

use super::files;
use rally_program::failure::Failure;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Folder of demonstrations, CSV `t,q1..qn`.
    #[arg(long)]
    demos: PathBuf,
    /// The model file (JSON).
    #[arg(long)]
    out: PathBuf,
    /// The robot, for its joint ranges and to find each stroke's hit.
    #[arg(long, default_value = files::DEFAULT_ROBOT)]
    robot: PathBuf,
    /// Basis functions per joint.
    #[arg(long, default_value_t = 20)]
    bases: usize,
}

pub fn run(args: &Args) -> Result<(), Failure> {
    if args.bases < 2 {
        return Err(Failure::BadInput(anyhow!("--bases must be at least 2")));
    }
    let (arm, head) = files::robot(&args.robot)?;
    let demos = files::demonstrations(&args.demos)?;
    let options = FitOptions {
        basis_count: args.bases,
        ..FitOptions::default()
    };
    let mut model = ProMp::fit(&demos, arm.joint_ranges(), &options)
        .map_err(|e| Failure::BadInput(e.into()))?;
    // The hit: where the racket head first passes forward through the hitting plane.
    let area = HittingArea::wam();
    let phases: Vec<f64> = demos
        .iter()
        .filter_map(|d| {
            area.crossing(&arm, &head, &d.times, &d.positions)
                .map(|(t, _)| (t - d.times[0]) / d.duration())
        })
        .collect();
    if !phases.is_empty() {
        model.hit_phase = Some(phases.iter().sum::<f64>() / phases.len() as f64);
    }
    files::write_model(&args.out, &model)?;
    rally_program::outln!(
        "{} demonstrations, {} joints × {} bases, mean duration {:.3} s, hit phase {} → {}",
        demos.len(),
        model.dof(),
        model.basis_count(),
        model.duration,
        model
            .hit_phase
            .map_or("unknown (no plane crossing)".to_owned(), |z| format!(
                "{z:.4} ({} of {} strokes cross the plane)",
                phases.len(),
                demos.len()
            )),
        args.out.display()
    );
    Ok(())
}
