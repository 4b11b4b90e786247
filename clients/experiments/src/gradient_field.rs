//! `rally exp gradient-field`: where risk-sensitive gradients point.
//! - Fig. 3.4: the 1-D deterministic linear system (eq. 3.12, a = 1, b = 0), PG and NPG
//!   directions over a (θ, σ) grid, risk-neutral, -averse and -seeking;
//! - Fig. 4.9: the toy throw, NPG directions of the mean over a (v_x, v_y) grid with
//!   Σ = I held fixed, for γ = 0, 10, −10.
//!
//! Every grid cell estimates one update direction from its own batch; all cells share
//! one random stream (common random numbers), so neighbouring arrows differ by the
//! policy, not by the noise.

use std::path::Path;

use nalgebra::{DMatrix, DVector};
use rally_core::policy::GaussianPolicy;
use rally_core::policy_search::{
    Batch, Pairing, Task, natural_direction, objective_gradient, score_matrix,
};
use rally_core::risk::Objective;
use rally_core::tasks::{LinearSystem, ToyThrow};
use rayon::prelude::*;
use serde::Serialize;

use crate::learning;
use crate::report;
use rally_figures::{self as plot, Arrow, Chart, Scale};
use rally_program::failure::Failure;
use rally_program::progress;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Cells per axis.
    #[arg(long, default_value_t = 15)]
    grid: usize,
    /// Episodes per cell for each direction.
    #[arg(long, default_value_t = 10_000)]
    samples: usize,
    /// |γ| of the averse and seeking panels of the linear system.
    #[arg(long, default_value_t = 1.0)]
    linear_gamma: f64,
    /// |γ| of the averse and seeking panels of the toy.
    #[arg(long, default_value_t = 10.0)]
    toy_gamma: f64,
    #[command(flatten)]
    output: learning::OutputArgs,
}

/// One panel: a task, an update rule and an objective over a grid.
#[derive(Clone, Copy)]
struct Panel {
    figure: Figure,
    natural: bool,
    objective: Objective,
}

#[derive(Clone, Copy, PartialEq)]
enum Figure {
    /// Fig. 3.4: (θ, σ) of the linear system.
    Linear,
    /// Fig. 4.9: (v_x, v_y) of the toy throw.
    Toy,
}

/// One cell's direction, a JSON line.
#[derive(Clone, Debug, Serialize)]
pub struct Cell {
    pub figure: &'static str,
    pub algo: &'static str,
    pub gamma: f64,
    /// θ and σ (linear) or v_x and v_y (toy).
    pub x: f64,
    pub y: f64,
    pub dx: f64,
    pub dy: f64,
    /// The objective J estimated on the cell's batch.
    pub objective: f64,
}

pub fn run(args: &Args) -> Result<(), Failure> {
    if args.grid < 2 || args.samples < 2 {
        return Err(Failure::BadInput(anyhow::anyhow!(
            "--grid and --samples must be at least 2"
        )));
    }
    for (name, gamma) in [
        ("--linear-gamma", args.linear_gamma),
        ("--toy-gamma", args.toy_gamma),
    ] {
        if !(gamma > 0.0 && gamma.is_finite()) {
            return Err(Failure::BadInput(anyhow::anyhow!(
                "{name} must be finite and > 0: got {gamma}"
            )));
        }
    }
    // The folder is made before the sweep, so a bad one fails at once.
    learning::out_dir(&args.output.out)?;
    let panels = panels(args.linear_gamma, args.toy_gamma);
    let bar = progress::bar(
        (panels.len() * args.grid * args.grid) as u64,
        args.output.quiet,
        "gradient-field",
    );
    let fields: Vec<(Panel, Vec<Cell>)> = panels
        .iter()
        .map(|&panel| {
            let cells = field(panel, args.grid, args.samples, &bar);
            (panel, cells)
        })
        .collect();
    bar.finish_and_clear();
    report::publish(
        &args.output,
        || {
            let all: Vec<&Cell> = fields.iter().flat_map(|(_, cells)| cells).collect();
            learning::print_json_lines(&all)
        },
        || print_summary(&fields),
        |folder| write_panels(folder, &fields, args.grid),
    )
}

/// Per panel its cells' CSV and its quiver plot.
fn write_panels(folder: &Path, fields: &[(Panel, Vec<Cell>)], grid: usize) -> Result<(), Failure> {
    for (panel, cells) in fields {
        let name = panel_name(panel);
        learning::write_csv(&folder.join(format!("{name}.csv")), cells.iter())?;
        let (x_label, y_label, what) = match panel.figure {
            Figure::Linear => ("θ", "σ", "linear system"),
            Figure::Toy => ("v_x m/s", "v_y m/s", "toy throw"),
        };
        let title = format!(
            "{} directions, {what}, {} (shade: J, bright = better)",
            if panel.natural { "NPG" } else { "PG" },
            risk_label(&panel.objective),
        );
        let arrows: Vec<Arrow> = cells
            .iter()
            .map(|c| Arrow {
                at: (c.x, c.y),
                direction: (c.dx, c.dy),
                value: c.objective,
            })
            .collect();
        plot::quiver(
            &folder.join(format!("{name}.png")),
            &Chart {
                title: &title,
                x_label,
                y_label,
                x_scale: Scale::Linear,
            },
            spacing(panel.figure, grid),
            &arrows,
        )
        .map_err(Failure::failed)?;
    }
    Ok(())
}

fn panels(linear_gamma: f64, toy_gamma: f64) -> Vec<Panel> {
    let risks = |gamma: f64| {
        [
            Objective::Neutral,
            Objective::Exponential { gamma },
            Objective::Exponential { gamma: -gamma },
        ]
    };
    let mut panels = Vec::new();
    for natural in [false, true] {
        for objective in risks(linear_gamma) {
            panels.push(Panel {
                figure: Figure::Linear,
                natural,
                objective,
            });
        }
    }
    for objective in risks(toy_gamma) {
        panels.push(Panel {
            figure: Figure::Toy,
            natural: true,
            objective,
        });
    }
    panels
}

fn risk_label(objective: &Objective) -> String {
    match objective.gamma() {
        g if g > 0.0 => format!("risk-averse γ = {g}"),
        g if g < 0.0 => format!("risk-seeking γ = {g}"),
        _ => "risk-neutral".to_owned(),
    }
}

fn panel_name(panel: &Panel) -> String {
    let figure = match panel.figure {
        Figure::Linear => "linear",
        Figure::Toy => "toy",
    };
    let risk = match panel.objective.gamma() {
        g if g > 0.0 => "averse",
        g if g < 0.0 => "seeking",
        _ => "neutral",
    };
    format!(
        "gradient_{figure}_{}_{risk}",
        if panel.natural { "npg" } else { "pg" }
    )
}

/// The grid's axes: θ ∈ [−2, 2] × σ ∈ [0.1, 2] for the linear system, (v_x, v_y) ∈
/// [1, 9]² around the toy's hyperbola v_x v_y = gτ/2 of throws that reach the target.
fn axes(figure: Figure) -> ((f64, f64), (f64, f64)) {
    match figure {
        Figure::Linear => ((-2.0, 2.0), (0.1, 2.0)),
        Figure::Toy => ((1.0, 9.0), (1.0, 9.0)),
    }
}

fn spacing(figure: Figure, grid: usize) -> (f64, f64) {
    let ((x0, x1), (y0, y1)) = axes(figure);
    let steps = (grid - 1) as f64;
    ((x1 - x0) / steps, (y1 - y0) / steps)
}

fn field(panel: Panel, grid: usize, samples: usize, bar: &indicatif::ProgressBar) -> Vec<Cell> {
    let ((x0, _), (y0, _)) = axes(panel.figure);
    let (sx, sy) = spacing(panel.figure, grid);
    (0..grid * grid)
        .into_par_iter()
        .map(|k| {
            let (x, y) = (x0 + sx * (k % grid) as f64, y0 + sy * (k / grid) as f64);
            let (direction, objective) = match panel.figure {
                Figure::Linear => linear_direction(panel, x, y, samples),
                Figure::Toy => toy_direction(panel, x, y, samples),
            };
            bar.inc(1);
            Cell {
                figure: match panel.figure {
                    Figure::Linear => "linear",
                    Figure::Toy => "toy",
                },
                algo: if panel.natural { "npg" } else { "pg" },
                gamma: panel.objective.gamma(),
                x,
                y,
                dx: direction.0,
                dy: direction.1,
                objective,
            }
        })
        .collect()
}

/// The scores G, the gradient g and J of one batch of `policy` on `task`.
fn estimate(
    task: &impl Task,
    policy: &GaussianPolicy,
    objective: &Objective,
    samples: usize,
) -> (DMatrix<f64>, DVector<f64>, f64) {
    let mut batch = Batch::new(task, policy, samples);
    batch.collect(task, policy, 0x6F1E, 0, false, 1, Pairing::Independent);
    let scores = score_matrix(policy, &batch);
    let gradient = objective_gradient(policy, &batch, objective);
    (scores, gradient, objective.value(&batch.returns))
}

/// The update direction of ω = [θ, log σ] as a direction in (θ, σ): dσ = σ·d log σ.
fn linear_direction(panel: Panel, theta: f64, sigma: f64, samples: usize) -> ((f64, f64), f64) {
    let system = LinearSystem { a: 1.0, b: 0.0 };
    let policy = GaussianPolicy::episodic(
        &DVector::from_element(1, theta),
        &DVector::from_element(1, sigma),
    );
    let (scores, gradient, objective) = estimate(&system, &policy, &panel.objective, samples);
    let direction = if panel.natural {
        natural_direction(&scores, &gradient, 1e-4).unwrap_or_else(|_| DVector::zeros(2))
    } else {
        gradient
    };
    ((direction[0], sigma * direction[1]), objective)
}

/// The NPG direction of the mean alone (Σ = I held fixed, as in Fig. 4.9).
fn toy_direction(panel: Panel, vx: f64, vy: f64, samples: usize) -> ((f64, f64), f64) {
    let toy = ToyThrow::thesis();
    let policy = GaussianPolicy::episodic(
        &DVector::from_row_slice(&[vx, vy]),
        &DVector::from_element(2, 1.0),
    );
    let (scores, gradient, objective) = estimate(&toy, &policy, &panel.objective, samples);
    // ω = [μ_x, μ_y, log σ_x, log σ_y]: keep the mean's rows.
    let mean_scores = scores.rows(0, 2).into_owned();
    let mean_gradient = gradient.rows(0, 2).into_owned();
    let direction =
        natural_direction(&mean_scores, &mean_gradient, 1e-4).unwrap_or_else(|_| DVector::zeros(2));
    ((direction[0], direction[1]), objective)
}

/// Per panel: the best cell, and what the arrows do there and overall.
fn print_summary(fields: &[(Panel, Vec<Cell>)]) {
    rally_program::outln!(
        "{:<34} {:>16} {:>10} {:>22}",
        "panel",
        "best cell",
        "J",
        "arrows"
    );
    for (panel, cells) in fields {
        let Some(best) = cells
            .iter()
            .max_by(|a, b| a.objective.total_cmp(&b.objective))
        else {
            continue;
        };
        let arrows = match panel.figure {
            Figure::Linear => {
                let shrinking = cells.iter().filter(|c| c.dy < 0.0).count();
                format!(
                    "{:.0} % shrink σ",
                    100.0 * shrinking as f64 / cells.len() as f64
                )
            }
            Figure::Toy => format!("|v| at best {:.2} m/s", best.x.hypot(best.y)),
        };
        rally_program::outln!(
            "{:<34} {:>16} {:>10.4} {:>22}",
            panel_name(panel),
            format!("({:.2}, {:.2})", best.x, best.y),
            best.objective,
            arrows
        );
    }
}
