//! Sismo command-line front end.
fn main() {}
