//! Shared math of the collision-imminent steering (CIS) stack.
//!
//! Everything here is plain computation with no middleware: the 3-DoF
//! bicycle model of the seed paper (read with `READING-NOTES.md`), its RK4
//! integrator, steady cornering, the drivable tube of quadrangles, the seed
//! road generator and the independent plan verifier. The planner and the
//! simulator both use this one model.

// Index loops mirror the matrix notation of the numerics.
#![allow(clippy::needless_range_loop)]

pub mod actuator;
pub mod body;
pub mod braking;
pub mod duration;
pub mod horizon;
pub mod jitter;
pub mod lane;
pub mod model;
pub mod params;
pub mod perception;
pub mod plant;
pub mod random;
pub mod rk4;
pub mod road;
pub mod sensor;
pub mod state;
pub mod stats;
pub mod steady;
pub mod text;
pub mod traffic;
pub mod tube;
pub mod verify;
pub mod wire;

pub use braking::{braking_avoids, BrakingModel, BrakingVerdict, Encounter};
pub use horizon::Horizon;
pub use lane::LaneCentre;
pub use params::{SteeringLimits, TireParams, VehicleParams};
pub use state::StateVector;
pub use tube::{DrivableTube, TubeError};
pub use verify::{Verdict, VerifierTolerances, Violation};
