//! One module per subcommand.

pub mod demo;
pub mod design;
pub mod dob;
pub mod experiment;
pub mod frf;
pub mod identify;
pub mod inverse;
pub mod iterate;
pub mod key;
pub mod rig;
pub mod rt;
pub mod run;
pub mod study;
pub mod twin;
