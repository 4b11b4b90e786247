//! rally's simulated WAM backend: a rapier3d world with the arm, its racket, a ball with
//! aerodynamic drag, a launcher and the floor.

pub mod arm;
pub mod backend;
pub mod world;
