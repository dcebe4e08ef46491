//! The command-line layer shared by every binary (the processes, the
//! remote tools and the `cis` CLI): one logging set-up and one definition
//! of the road flags, so that each binary's `--help` and log read alike.
//! No middleware: the `cis` CLI uses it too.

pub mod exit;
pub mod logging;
pub mod road;
