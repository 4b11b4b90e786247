//! The shipped robot, ProMP, the aimed demonstrations and the zero policy, as every test
//! and benchmark uses them.

use nalgebra::DVector;
use rally_core::hitting::{
    self, ACTION_DIM, AIMED_COUNT, CONTEXT_DIM, ContactPrior, DEMO_CLEARANCE,
};
use rally_core::movement::{ProMp, StrokeOptions, SyntheticStroke};
use rally_core::policy::{Features, GaussianPolicy, RandomFourierFeatures};
use rally_core::robot::{Arm, Frame, RACKET_HEAD};
use rally_core::scene::SimConfig;
use rand::SeedableRng;
use rand::rngs::SmallRng;

use crate::domain::workspace_root;

/// config/wam7.urdf.
pub fn urdf() -> String {
    read("config/wam7.urdf")
}

/// The WAM and its racket head.
pub fn arm() -> (Arm, Frame) {
    let arm = Arm::from_urdf(&urdf(), RACKET_HEAD).expect("config/wam7.urdf parses");
    let head = arm.frame(RACKET_HEAD).expect("a racket head").clone();
    (arm, head)
}

/// The contact-aware prior of the default scene on the shipped arm, at the clearance the
/// shipped demonstrations were made with.
pub fn prior() -> ContactPrior {
    ContactPrior::of_scene(&SimConfig::default(), &urdf(), DEMO_CLEARANCE)
        .expect("config/wam7.urdf parses")
}

/// The default aimed demonstrations (what `rally promp demos` writes to config/demos).
pub fn aimed_strokes() -> Vec<SyntheticStroke> {
    let prior = prior();
    let throws = SimConfig::default().launcher;
    let targets = hitting::aimed_targets(&prior);
    let options = StrokeOptions::default();
    hitting::aimed_strokes(&prior, &throws, targets, AIMED_COUNT, &options)
        .expect("the aimed strokes are reachable")
        .0
}

/// config/promp.json.
pub fn promp() -> ProMp {
    serde_json::from_str(&read("config/promp.json")).expect("config/promp.json parses")
}

/// θ = 0 with σ = 0.5: the ProMP's own mean at the hit.
pub fn zero_policy() -> GaussianPolicy {
    GaussianPolicy::episodic(
        &DVector::zeros(ACTION_DIM),
        &DVector::from_element(ACTION_DIM, 0.5),
    )
}

/// θ = 0 on the state's 800 random Fourier features (the thesis's count, seed 1, unit
/// bandwidth) with exploration σ: the size of policy rallyd commits with and a learner
/// pushes.
pub fn rff_policy(sigma: f64) -> GaussianPolicy {
    let mut rng = SmallRng::seed_from_u64(1);
    let rff = RandomFourierFeatures::new(800, CONTEXT_DIM, 1.0, &mut rng);
    GaussianPolicy::contextual(
        Features::RandomFourier(rff),
        &DVector::zeros(ACTION_DIM),
        &DVector::from_element(ACTION_DIM, sigma),
    )
}

/// A file of the repository, by its path from the root.
pub fn read(path: &str) -> String {
    let path = workspace_root().join(path);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
}

/// The `[policy]` of a test's prior: fitted on 3 000 states, in a quarter of the shipped
/// 12 000's time. Measured on 1 000 balls of the fast task: 100 % returned by both, a
/// median 0.14 m from τ_des against 0.12 m.
pub const QUICK_PRIOR: &str = "model_states = 3000";

/// A learn config in `dir`: config/learn.toml's defaults with `policy` as its `[policy]`
/// keys and the shipped files named absolutely (a config's paths are relative to its
/// folder): a test's prior can be fitted on fewer states (`model_states`) than the
/// shipped 12 000, which take 20 s of planning.
pub fn learn_config(dir: &std::path::Path, policy: &str) -> String {
    let config = workspace_root().join("config");
    let text = format!(
        "[policy]\n{policy}\n[files]\nurdf = {:?}\npromp = {:?}\nsim = {:?}\n",
        config.join("wam7.urdf"),
        config.join("promp.json"),
        config.join("sim.toml")
    );
    let file = dir.join("learn.toml");
    std::fs::write(&file, text).unwrap_or_else(|e| panic!("writing {}: {e}", file.display()));
    file.to_string_lossy().into_owned()
}
