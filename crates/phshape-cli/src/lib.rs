//! The `phshape` command-line tool as a library: file schemas, knot selections and one module
//! per subcommand. `main.rs` only parses arguments and maps results to exit codes.

pub mod commands;
pub mod frames;
pub mod plot;
pub mod pose;
pub mod robot;
pub mod spec;

/// Input the user can fix (a malformed file, a bad argument): the binary exits with code 2
/// for it, and 1 for anything else.
#[derive(Debug)]
pub struct InputError(pub anyhow::Error);

impl std::fmt::Display for InputError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:#}", self.0)
    }
}

impl std::error::Error for InputError {}
