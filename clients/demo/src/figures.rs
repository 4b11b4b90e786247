//! The demo's figures and table: the hitting plane with hits and misses, the court with
//! each landing joined to its target, and the EKF's prediction of one ball's crossing
//! against the truth (as the thesis's Fig. 5.4).

use std::path::Path;

use rally_core::court::Court;

use crate::PredictionTrace;
use crate::ball::Ball;
use rally_figures::{self as plot, Chart, Scale, Series};
use rally_program::failure::Failure;

pub fn write(
    out: &Path,
    balls: &[Ball],
    trace: &PredictionTrace,
    court: &Court,
) -> Result<(), Failure> {
    rally_program::write_csv(&out.join("balls.csv"), balls.iter().map(Row::of))?;
    hitting_plane(out, balls)?;
    landings(out, balls, court)?;
    if let Some(truth) = balls.iter().find_map(|b| b.crossing)
        && !trace.is_empty()
    {
        prediction(out, trace, truth)?;
    }
    Ok(())
}

fn chart<'a>(title: &'a str, x_label: &'a str, y_label: &'a str) -> Chart<'a> {
    Chart {
        title,
        x_label,
        y_label,
        x_scale: Scale::Linear,
    }
}

/// Where each ball crossed the plane (or, met before it, where rallyd predicted it),
/// hit or missed.
fn hitting_plane(out: &Path, balls: &[Ball]) -> Result<(), Failure> {
    let at_plane = |b: &Ball| b.crossing.or(b.predicted).map(|[y, z]| (y, z));
    let group = |name: &str, hit: bool| Series {
        name: name.into(),
        points: balls
            .iter()
            .filter(|b| b.hit == hit)
            .filter_map(at_plane)
            .collect(),
    };
    plot::scatter_groups(
        &out.join("hitting_plane.png"),
        &chart("Balls at the hitting plane", "y (m)", "z (m)"),
        &[group("missed", false), group("hit", true)],
    )
    .map_err(Failure::failed)
}

/// The court with each hit ball's landing, returned or not, joined to its target.
fn landings(out: &Path, balls: &[Ball], court: &Court) -> Result<(), Failure> {
    let landing = |b: &Ball| b.landing.map(|l| (l[0], l[1]));
    let struck = |returned: bool| {
        balls
            .iter()
            .filter(move |b| b.hit && b.returned == returned)
            .filter_map(landing)
            .collect()
    };
    let groups = [
        Series {
            name: "not returned".into(),
            points: struck(false),
        },
        Series {
            name: "returned".into(),
            points: struck(true),
        },
        Series {
            name: "target τ_des".into(),
            points: balls
                .iter()
                .filter_map(|b| b.target.map(|[x, y]| (x, y)))
                .collect(),
        },
    ];
    let mut lines = court_lines(court);
    lines.extend(balls.iter().filter(|b| b.hit).filter_map(|b| {
        let (l, [x, y]) = (landing(b)?, b.target?);
        Some(vec![l, (x, y)])
    }));
    plot::map(
        &out.join("landing.png"),
        &chart(
            "Where the hit balls land, each joined to its target",
            "x (m)",
            "y (m)",
        ),
        &lines,
        &groups,
    )
    .map_err(Failure::failed)
}

/// The EKF's predicted crossing of one ball against its `truth` (y, z).
fn prediction(out: &Path, trace: &PredictionTrace, truth: [f64; 2]) -> Result<(), Failure> {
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
    .map_err(Failure::failed)
}

/// The opponent's half and the net, as polylines on the floor.
fn court_lines(court: &Court) -> Vec<Vec<(f64, f64)>> {
    let ([x0, x1], [y0, y1]) = (court.opponent_x, court.opponent_y);
    let half = court.net_width / 2.0;
    vec![
        vec![(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)],
        vec![(court.net_x, -half), (court.net_x, half)],
    ]
}

#[derive(serde::Serialize)]
struct Row {
    ball: usize,
    hit: bool,
    returned: bool,
    net: bool,
    committed: bool,
    let_go: Option<&'static str>,
    crossing_y: Option<f64>,
    crossing_z: Option<f64>,
    predicted_y: Option<f64>,
    predicted_z: Option<f64>,
    landing_x: Option<f64>,
    landing_y: Option<f64>,
    target_x: Option<f64>,
    target_y: Option<f64>,
    cost: Option<f64>,
}

impl Row {
    fn of(b: &Ball) -> Self {
        Self {
            ball: b.ball,
            hit: b.hit,
            returned: b.returned,
            net: b.net,
            committed: b.committed,
            let_go: b.let_go,
            crossing_y: b.crossing.map(|c| c[0]),
            crossing_z: b.crossing.map(|c| c[1]),
            predicted_y: b.predicted.map(|c| c[0]),
            predicted_z: b.predicted.map(|c| c[1]),
            landing_x: b.landing.map(|l| l[0]),
            landing_y: b.landing.map(|l| l[1]),
            target_x: b.target.map(|t| t[0]),
            target_y: b.target.map(|t| t[1]),
            cost: b.cost,
        }
    }
}
