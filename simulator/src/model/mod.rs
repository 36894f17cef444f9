//! Plant models: pure, clock-free, stepped with an explicit `dt`.
//!
//! - [`paper_plant`]: the paper's Euler-form model (Eqs. 1–10), inputs U1..U4.
//! - [`rigid_body`]: the Mambo as a 6-DOF quaternion rigid body, inputs are four motor commands.
//! - [`rotor`]: rotor geometry, thrust/torque constants and the motor lag of the rigid body.

pub mod paper_plant;
pub mod rigid_body;
pub mod rotor;
