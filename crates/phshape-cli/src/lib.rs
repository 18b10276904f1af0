//! The `phshape` command-line tool as a library: file schemas, knot selections and one module
//! per subcommand. `main.rs` only parses arguments and maps results to exit codes.

pub mod commands;
pub mod plot;
pub mod pose;
pub mod spec;
