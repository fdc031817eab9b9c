//! The digital twin of the shake table and its linearisation.
//!
//! [`RigParams`] holds every physical parameter in SI units (the rig TOML file
//! maps onto it one to one). [`Twin`] integrates the nonlinear model with fixed-step
//! RK4 and produces what the controller would read: sampled, filtered, noisy,
//! quantised sensors, with the commands it writes held by a quantising DAC and
//! applied one sample late. [`linearise`] gives the Jacobian, ωh, ξh and Kv at an
//! operating point, beside the analytic Merritt model of the paper's eq. 4.

mod linear;
mod rig;
mod twin;

pub use linear::{Linearisation, MerrittModel, linearise, merritt};
pub use rig::{
    AccelLocation, CylinderParams, EndStopParams, FrictionParams, HydraulicParams, JointParams,
    LimitParams, MassParams, RigParams, SensorParams, SimulationParams, SpecimenParams,
    ValveParams,
};
pub use twin::{Measurement, Twin, TwinState};
