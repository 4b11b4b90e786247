//! The demo's figures and table: the hitting plane with hits and misses, the landing
//! points, and the EKF's prediction of one ball's crossing against the truth (as the
//! thesis's Fig. 5.4).

use std::path::Path;

use nalgebra::Vector3;

use crate::{Ball, PredictionTrace};
use rally_cli::failure::Failure;
use rally_figures::{self as plot, Chart, Scale, Series};

pub fn write(
    out: &Path,
    balls: &[Ball],
    trace: &PredictionTrace,
    target: Vector3<f64>,
) -> Result<(), Failure> {
    rally_cli::write_csv(&out.join("balls.csv"), balls.iter().map(Row::of))?;
    // Where each ball crossed the plane (or, met before it, where rallyd predicted it).
    let at_plane = |b: &Ball| b.crossing.or(b.predicted).map(|[y, z]| (y, z));
    let group = |name: &str, hit: bool| Series {
        name: name.into(),
        points: balls
            .iter()
            .filter(|b| b.hit == hit)
            .filter_map(at_plane)
            .collect(),
    };
    let chart = |title, x_label, y_label| Chart {
        title,
        x_label,
        y_label,
        x_scale: Scale::Linear,
    };
    plot::scatter_groups(
        &out.join("hitting_plane.png"),
        &chart("Balls at the hitting plane", "y (m)", "z (m)"),
        &[group("hit", true), group("missed", false)],
    )
    .map_err(Failure::Failed)?;
    let landings = Series {
        name: "returned balls".into(),
        points: balls
            .iter()
            .filter(|b| b.hit)
            .filter_map(|b| b.landing)
            .map(|l| (l[0], l[1]))
            .collect(),
    };
    let goal = Series {
        name: "target τ_des".into(),
        points: vec![(target.x, target.y)],
    };
    plot::scatter_groups(
        &out.join("landing.png"),
        &chart("Where the returned balls land", "x (m)", "y (m)"),
        &[landings, goal],
    )
    .map_err(Failure::Failed)?;
    if let Some(truth) = balls.iter().find_map(|b| b.crossing)
        && !trace.is_empty()
    {
        let series = |name: &str, f: fn(&(f64, f64, f64)) -> f64, true_value: f64| {
            [
                Series {
                    name: format!("predicted {name}"),
                    points: trace.iter().map(|p| (p.0, f(p))).collect(),
                },
                Series {
                    name: format!("true {name}"),
                    points: trace.iter().map(|p| (p.0, true_value)).collect(),
                },
            ]
        };
        let [py, ty] = series("y", |p| p.1, truth[0]);
        let [pz, tz] = series("z", |p| p.2, truth[1]);
        plot::lines(
            &out.join("ekf_prediction.png"),
            &chart(
                "The EKF's predicted crossing of one ball against the truth (Fig. 5.4)",
                "time to the crossing (s)",
                "m",
            ),
            &[py, ty, pz, tz],
        )
        .map_err(Failure::Failed)?;
    }
    Ok(())
}

#[derive(serde::Serialize)]
struct Row {
    ball: usize,
    hit: bool,
    committed: bool,
    let_go: Option<&'static str>,
    crossing_y: Option<f64>,
    crossing_z: Option<f64>,
    predicted_y: Option<f64>,
    predicted_z: Option<f64>,
    landing_x: Option<f64>,
    landing_y: Option<f64>,
    cost: Option<f64>,
}

impl Row {
    fn of(b: &Ball) -> Self {
        Self {
            ball: b.ball,
            hit: b.hit,
            committed: b.committed,
            let_go: b.let_go,
            crossing_y: b.crossing.map(|c| c[0]),
            crossing_z: b.crossing.map(|c| c[1]),
            predicted_y: b.predicted.map(|c| c[0]),
            predicted_z: b.predicted.map(|c| c[1]),
            landing_x: b.landing.map(|l| l[0]),
            landing_y: b.landing.map(|l| l[1]),
            cost: b.cost,
        }
    }
}
