//! What every command shares: errors and exit codes, values typed on the command
//! line, the link to a table in real time, and the preparation of a test.

pub mod args;
pub mod error;
pub mod link;
pub mod prepare;
