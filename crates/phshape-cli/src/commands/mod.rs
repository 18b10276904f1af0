//! One module per `phshape` subcommand.

pub mod reconstruct;
pub mod study;
