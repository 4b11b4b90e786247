//! A hitting policy file (a GaussianPolicy as JSON, what `rally learn` writes), read and
//! checked, with the file named in every error.

use std::path::Path;

use anyhow::anyhow;
use rally_core::policy::GaussianPolicy;

use crate::failure::Failure;

pub fn read(path: &Path) -> Result<GaussianPolicy, Failure> {
    let text = crate::read_text(path)
        .map_err(|e| Failure::BadInput(anyhow!("reading {}: {e}", path.display())))?;
    GaussianPolicy::from_json(&text)
        .map_err(|e| Failure::BadInput(anyhow!("{}: {e}", path.display())))
}
