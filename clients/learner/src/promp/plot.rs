//! `rally promp plot`: thesis Figs. 5.2 and 5.3 — the demonstrations with the ProMP's
//! mean ± 2σ per joint, and where each demonstration's racket head crosses the hitting
//! plane.

use std::path::PathBuf;

use anyhow::Context;
use rally_core::robot::HittingArea;

use super::files;
use rally_figures::{self as plot, BandPanel, Chart, Scale};
use rally_program::failure::Failure;

#[derive(Debug, clap::Args)]
pub struct Args {
    #[arg(long)]
    model: PathBuf,
    #[arg(long)]
    demos: PathBuf,
    /// Folder for promp_joints.png and promp_hits.png.
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value = files::DEFAULT_ROBOT)]
    robot: PathBuf,
}

pub fn run(args: &Args) -> Result<(), Failure> {
    let model = files::read_model(&args.model)?;
    let demos = files::demonstrations(&args.demos)?;
    let (arm, head) = files::robot(&args.robot)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))
        .map_err(Failure::failed)?;
    // Everything over the phase, drawn in seconds of the model's mean duration.
    let steps = 400;
    let distributions: Vec<_> = (0..=steps)
        .map(|k| {
            let z = k as f64 / steps as f64;
            (z * model.duration, model.distribution(z, model.duration))
        })
        .collect();
    let panels: Vec<BandPanel> = (0..model.dof())
        .map(|j| {
            let lines = demos
                .iter()
                .map(|d| {
                    d.phases()
                        .zip(d.positions.row(j).iter())
                        .map(|(z, q)| (z * model.duration, *q))
                        .collect()
                })
                .collect();
            let at = |sign: f64| {
                distributions
                    .iter()
                    .map(|(t, s)| (*t, s.q[j] + sign * 2.0 * s.covariance[(j, j)].sqrt()))
                    .collect()
            };
            BandPanel {
                title: format!("{} (rad)", model.joints[j].name),
                lines,
                mean: at(0.0),
                lower: at(-1.0),
                upper: at(1.0),
            }
        })
        .collect();
    let joints = args.out.join("promp_joints.png");
    plot::bands(
        &joints,
        &format!("{} demonstrations and the ProMP mean ± 2σ", demos.len()),
        "time (s), at the mean duration",
        &panels,
    )
    .map_err(Failure::failed)?;
    let area = HittingArea::wam();
    let hits: Vec<(f64, f64)> = demos
        .iter()
        .filter_map(|d| area.crossing(&arm, &head, &d.times, &d.positions))
        .map(|(_, p)| (p.y, p.z))
        .collect();
    let hits_path = args.out.join("promp_hits.png");
    plot::scatter(
        &hits_path,
        &Chart {
            title: &format!(
                "Racket head at the hitting plane x = {} m ({} of {} strokes)",
                area.plane_x,
                hits.len(),
                demos.len()
            ),
            x_label: "y (m)",
            y_label: "z (m)",
            x_scale: Scale::Linear,
        },
        &hits,
    )
    .map_err(Failure::failed)?;
    rally_program::outln!("{} and {}", joints.display(), hits_path.display());
    Ok(())
}
