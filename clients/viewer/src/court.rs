//! The court in the view, logged once: the net as a translucent wall with its top edge,
//! and the opponent's half as its outline on the floor.

use crate::rerun;
use rally_core::court::Court;

pub fn log(rec: &rerun::RecordingStream, court: &Court) -> anyhow::Result<()> {
    let (x, h, half) = (
        court.net_x as f32,
        court.net_height as f32,
        0.5 * court.net_width as f32,
    );
    rec.log_static(
        "world/court/net",
        &rerun::Boxes3D::from_centers_and_half_sizes([[x, 0.0, 0.5 * h]], [[0.005, half, 0.5 * h]])
            .with_colors([rerun::Color::from_unmultiplied_rgba(200, 200, 200, 60)])
            .with_fill_mode(rerun::FillMode::Solid),
    )?;
    rec.log_static(
        "world/court/net_top",
        &rerun::LineStrips3D::new([[[x, -half, h], [x, half, h]]])
            .with_colors([rerun::Color::from_rgb(240, 240, 240)]),
    )?;
    let ([x0, x1], [y0, y1]) = (court.opponent_x, court.opponent_y);
    let corners =
        [[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]].map(|[x, y]| [x as f32, y as f32, 0.0]);
    rec.log_static(
        "world/court/opponent",
        &rerun::LineStrips3D::new([corners]).with_colors([rerun::Color::from_rgb(80, 160, 255)]),
    )?;
    Ok(())
}
