//! One module per `phshape` subcommand.

pub mod bench;
pub mod calibrate;
pub mod demo;
pub mod figure;
pub mod reconstruct;
pub mod study;
pub mod track;
