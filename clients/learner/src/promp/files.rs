//! Reading the robot, demonstration folders and ProMP models, with errors that name the
//! file.

use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow};
use rally_core::movement::{Demonstration, ProMp, check_consistent};
use rally_core::robot::{Arm, Frame};

use rally_program::failure::Failure;

/// The URDF in the repository, as run from its root.
pub const DEFAULT_ROBOT: &str = "config/wam7.urdf";
/// The link whose frame is the racket head's.
pub const HEAD_LINK: &str = rally_core::robot::RACKET_HEAD;

/// The arm from `path` and its racket-head frame.
pub fn robot(path: &Path) -> Result<(Arm, Frame), Failure> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading the robot {}", path.display()))
        .map_err(Failure::BadInput)?;
    let arm = Arm::from_urdf(&text, HEAD_LINK)
        .with_context(|| path.display().to_string())
        .map_err(Failure::BadInput)?;
    let head = arm
        .frame(HEAD_LINK)
        .cloned()
        .ok_or_else(|| Failure::BadInput(anyhow!("{} has no {HEAD_LINK} link", path.display())))?;
    Ok((arm, head))
}

/// Every `*.csv` in `dir`, in name order, checked to share one joint count.
pub fn demonstrations(dir: &Path) -> Result<Vec<Demonstration>, Failure> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading the demonstrations folder {}", dir.display()))
        .map_err(Failure::BadInput)?
        .filter_map(|entry| entry.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "csv"))
        .collect();
    paths.sort();
    if paths.is_empty() {
        return Err(Failure::BadInput(anyhow!(
            "{} holds no .csv demonstrations",
            dir.display()
        )));
    }
    let demos = paths
        .iter()
        .map(|path| {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))
                .map_err(Failure::BadInput)?;
            Demonstration::parse_csv(&text, &path.display().to_string())
                .map_err(|e| Failure::BadInput(e.into()))
        })
        .collect::<Result<Vec<_>, _>>()?;
    check_consistent(&demos).map_err(|e| Failure::BadInput(e.into()))?;
    Ok(demos)
}

/// A ProMP model, JSON. (Not TOML: nalgebra's matrices do not serialise to it, and a
/// 140 × 140 covariance is no file to edit by hand.)
pub fn read_model(path: &Path) -> Result<ProMp, Failure> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading the model {}", path.display()))
        .map_err(Failure::BadInput)?;
    ProMp::from_json(&text).map_err(|e| Failure::BadInput(anyhow!("{}: {e}", path.display())))
}

/// Writes `model`, checked first: a model that would not read back is not written.
pub fn write_model(path: &Path, model: &ProMp) -> Result<(), Failure> {
    rally_core::check::Validate::validate(model).map_err(|e| {
        Failure::Failed(anyhow!(
            "the model for {} is not usable: {e}",
            path.display()
        ))
    })?;
    let text = serde_json::to_string(model).map_err(|e| Failure::Failed(e.into()))?;
    std::fs::write(path, text)
        .with_context(|| format!("writing {}", path.display()))
        .map_err(Failure::failed)
}
