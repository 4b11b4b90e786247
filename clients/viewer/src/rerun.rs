//! The part of Rerun's logging SDK the view uses, under the `rerun` name its docs and
//! examples use: the recording stream and blueprints (`re_sdk`) and the archetypes with
//! their colours and quaternions (`re_sdk_types`). The `rerun` crate itself would add
//! its data-platform client, and with it an OAuth HTTP stack and a C crypto library —
//! a quarter of the view's build for nothing the view logs.

pub use re_sdk::*;
pub use re_sdk_types::archetypes::*;
pub use re_sdk_types::components::{Color, FillMode};
pub use re_sdk_types::datatypes::Quaternion;
