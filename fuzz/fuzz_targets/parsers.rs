//! Every parser of a file a user or another process hands rally, on one input: the
//! policy and ProMP JSON readers, the estimator, sim and rallyd TOML configs, and a
//! demonstration's CSV. None may panic; whatever one accepts must pass its own check.

#![no_main]

use libfuzzer_sys::fuzz_target;
use rally_core::check::Validate;
use rally_core::estimation::EstimatorConfig;
use rally_core::movement::{Demonstration, ProMp};
use rally_core::policy::GaussianPolicy;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(policy) = GaussianPolicy::from_json(text) {
        assert!(policy.validate().is_ok());
    }
    if let Ok(model) = ProMp::from_json(text) {
        assert!(model.validate().is_ok());
    }
    if let Ok(config) = EstimatorConfig::from_toml_str(text) {
        assert!(config.validate().is_ok());
    }
    if let Ok(config) = rally_core::scene::SimConfig::from_toml(text) {
        assert!(config.validate().is_ok());
    }
    if let Ok(config) = rallyd::config::RallydConfig::from_toml(text) {
        assert!(config.validate().is_ok());
    }
    let _ = Demonstration::parse_csv(text, "fuzz.csv");
});
