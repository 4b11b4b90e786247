//! The thesis's learning tasks of ch. 3–4, as [`Task`](crate::policy_search::Task)s.

mod linear;
mod portfolio;
mod toy_throw;

pub use linear::LinearSystem;
pub use portfolio::{Portfolio, softmax};
pub use toy_throw::{ToyStart, ToyThrow};
