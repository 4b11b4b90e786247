//! `rally promp condition`: the ProMP conditioned on a via point [q; q̇] at the hit,
//! time-scaled to a duration, as its mean trajectory at 500 Hz.

use std::io::Write;
use std::path::PathBuf;

use anyhow::anyhow;
use rally_core::movement::ViaPointConditioner;
use serde::Serialize;

use super::files;
use rally_program::failure::Failure;

#[derive(Debug, clap::Args)]
pub struct Args {
    #[arg(long)]
    model: PathBuf,
    /// Phase of the via point in [0, 1] [default: the model's hit phase].
    #[arg(long)]
    hit_phase: Option<f64>,
    /// Joint positions at the via point, rad, comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        allow_negative_numbers = true,
        required = true
    )]
    q: Vec<f64>,
    /// Joint velocities at the via point, rad/s, comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        allow_negative_numbers = true,
        required = true
    )]
    qd: Vec<f64>,
    /// Duration of the whole movement, s.
    #[arg(long)]
    duration: f64,
    /// Observation noise: standard deviation on every via value (0: pass through it).
    #[arg(long, default_value_t = 0.0)]
    noise: f64,
    /// Setpoints per second.
    #[arg(long, default_value_t = 500.0)]
    rate: f64,
    /// One JSON object instead of a summary.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct Sample {
    t: f64,
    q: Vec<f64>,
    qd: Vec<f64>,
}

#[derive(Serialize)]
struct Output {
    via_time: f64,
    samples: Vec<Sample>,
}

pub fn run(args: &Args) -> Result<(), Failure> {
    let model = files::read_model(&args.model)?;
    let phase = args.hit_phase.or(model.hit_phase).ok_or_else(|| {
        Failure::BadInput(anyhow!("the model has no hit phase: give --hit-phase"))
    })?;
    if !(0.0..=1.0).contains(&phase) {
        return Err(Failure::BadInput(anyhow!(
            "--hit-phase must be in [0, 1], got {phase}"
        )));
    }
    if !(args.rate > 0.0 && args.rate.is_finite()) {
        return Err(Failure::BadInput(anyhow!("--rate must be finite and > 0")));
    }
    let mut conditioner = ViaPointConditioner::new(&model, phase);
    let mut weights = vec![0.0; model.mean.len()];
    conditioner
        .condition_mean(&args.q, &args.qd, args.duration, args.noise, &mut weights)
        .map_err(|e| Failure::BadInput(e.into()))?;
    let mut trajectory = model.trajectory(&weights.into(), args.duration);
    let via_time = phase * args.duration;
    let mut times: Vec<f64> = (0..)
        .map(|k| k as f64 / args.rate)
        .take_while(|t| *t <= args.duration + 1e-12)
        .collect();
    for extra in [via_time, args.duration] {
        if !times.iter().any(|t| (t - extra).abs() < 1e-9) {
            times.push(extra);
        }
    }
    times.sort_by(f64::total_cmp);
    let dof = model.dof();
    let samples: Vec<Sample> = times
        .iter()
        .map(|&t| {
            let (mut q, mut qd, mut qdd) = (vec![0.0; dof], vec![0.0; dof], vec![0.0; dof]);
            trajectory.setpoint(t, &mut q, &mut qd, &mut qdd);
            Sample { t, q, qd }
        })
        .collect();
    let mut stdout = std::io::stdout().lock();
    if args.json {
        let text = serde_json::to_string(&Output { via_time, samples })
            .map_err(|e| Failure::Failed(e.into()))?;
        writeln!(stdout, "{text}")?;
    } else {
        let at = samples.iter().find(|s| (s.t - via_time).abs() < 1e-9);
        let off = at.map_or(f64::NAN, |s| {
            s.q.iter()
                .zip(&args.q)
                .chain(s.qd.iter().zip(&args.qd))
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max)
        });
        writeln!(
            stdout,
            "{} setpoints over {:.3} s; via point at t = {via_time:.4} s, off by {off:.2e} (q, q̇)",
            samples.len(),
            args.duration
        )?;
    }
    Ok(())
}
