//! Commands that talk to running processes over iceoryx2: `rally launch`,
//! `rally status`, `rally episodes`, `rally policy push`, `rally target` — the last four
//! also to a stack on another machine, through its bridge ([`link`]).

pub mod launch;
pub mod link;
pub mod policy;
pub mod status;
pub mod target;
