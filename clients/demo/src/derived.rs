//! Config files the demo derives from the shipped ones for one run: the keys it sets laid
//! over the file, written to the output folder, the file's own `[files]` still named
//! where they are.

use std::path::Path;

use anyhow::anyhow;
use rally_program::failure::Failure;

/// `config` (relative to `root`) with `keys` laid over it — each `(section, key,
/// value)` — written to `out/name`; returns the path written.
pub fn write(
    root: &Path,
    config: &str,
    out: &Path,
    name: &str,
    keys: &[(&str, &str, toml::Value)],
) -> Result<String, Failure> {
    let path = root.join(config);
    let text = std::fs::read_to_string(&path)
        .map_err(|e| Failure::Failed(anyhow!("reading {}: {e}", path.display())))?;
    let mut table: toml::Table = text
        .parse()
        .map_err(|e| Failure::Failed(anyhow!("{}: {e}", path.display())))?;
    for (section, key, value) in keys {
        let entry = table
            .entry(*section)
            .or_insert_with(|| toml::Value::Table(Default::default()));
        if let Some(entry) = entry.as_table_mut() {
            entry.insert((*key).into(), value.clone());
        }
    }
    // Its files are named relative to its own folder: they stay where they are.
    let folder = path.parent().unwrap_or(Path::new("."));
    if let Some(files) = table.get_mut("files").and_then(|f| f.as_table_mut()) {
        for (_, value) in files.iter_mut() {
            if let Some(file) = value.as_str().filter(|f| Path::new(f).is_relative()) {
                *value = toml::Value::String(folder.join(file).to_string_lossy().into_owned());
            }
        }
    }
    let written = out.join(name);
    std::fs::write(&written, table.to_string())
        .map_err(|e| Failure::Failed(anyhow!("writing {}: {e}", written.display())))?;
    Ok(written.to_string_lossy().into_owned())
}

/// The sim's and the learner's configs of this run (relative to `root`, or written to
/// `out`): the shipped ones, or with `--spin` a sim whose launcher spins its balls and a
/// learner whose prior is fitted on those balls (so that its policy knows their spin).
pub fn sim_and_learner(
    args: &crate::Args,
    root: &Path,
    out: &Path,
) -> Result<(String, String), Failure> {
    let learn = match &args.learn_config {
        Some(given) => given.to_string_lossy().into_owned(),
        None => args.ball.config_file("learn.toml"),
    };
    let sim = args.ball.config_file("sim.toml");
    let Some(spin) = args.spin else {
        return Ok((sim, learn));
    };
    let kind = toml::Value::try_from(spin.kind).map_err(|e| Failure::Failed(e.into()))?;
    let rate = toml::Value::Array(spin.rate.map(toml::Value::Float).to_vec());
    let keys = [
        ("launcher", "spin_kind", kind),
        ("launcher", "spin_rad_s", rate),
    ];
    let spun = write(root, &sim, out, "sim-spin.toml", &keys)?;
    let spun = std::path::absolute(&spun).map_err(|e| Failure::Failed(e.into()))?;
    let keys = [(
        "files",
        "sim",
        toml::Value::String(spun.to_string_lossy().into_owned()),
    )];
    let learn = write(root, &learn, out, "learn-spin.toml", &keys)?;
    Ok((spun.to_string_lossy().into_owned(), learn))
}
