//! One module per subcommand.

pub mod demo;
pub mod frf;
pub mod identify;
