//! The racket's strung head: an ellipse in the x–y plane of its frame, z its normal.

use nalgebra::Point3;

use super::model::ModelError;

/// The racket's strung face, on its head link.
#[derive(Clone, Debug, PartialEq)]
pub struct Racket {
    /// The link whose frame is the head's: origin at its centre, x along the handle
    /// towards the tip, z the face normal.
    pub head_link: String,
    /// Semi-axes of the strung ellipse along x and y, m.
    pub semi_axes: (f64, f64),
}

impl Racket {
    /// The head of link `head_link`, whose collision box (URDF has no ellipse) bounds
    /// the strung ellipse: its x and y half-extents are the semi-axes.
    pub fn from_urdf(text: &str, head_link: &str) -> Result<Self, ModelError> {
        let robot =
            urdf_rs::read_from_string(text).map_err(|e| ModelError::Parse(e.to_string()))?;
        let link = robot
            .links
            .iter()
            .find(|l| l.name == head_link)
            .ok_or_else(|| ModelError::NoSuchLink(head_link.to_owned()))?;
        let size = link
            .collision
            .iter()
            .find_map(|c| match &c.geometry {
                urdf_rs::Geometry::Box { size } => Some(size.0),
                _ => None,
            })
            .ok_or_else(|| {
                ModelError::Parse(format!(
                    "link `{head_link}` has no collision box for the head"
                ))
            })?;
        Ok(Self {
            head_link: head_link.to_owned(),
            semi_axes: (0.5 * size[0], 0.5 * size[1]),
        })
    }

    /// Whether a point, in the head's frame, projects into the strung ellipse.
    pub fn covers(&self, point: &Point3<f64>) -> bool {
        let (a, b) = self.semi_axes;
        (point.x / a).powi(2) + (point.y / b).powi(2) <= 1.0
    }
}
