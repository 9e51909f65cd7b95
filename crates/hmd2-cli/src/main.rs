//! `hmd2`: the command-line tool.
fn main() {}
