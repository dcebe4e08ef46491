//! How a binary ends when it fails: one line, `<binary>: <why>`, and an
//! exit code chosen by the failure's kind, never by its text. The kind is
//! decided where the error is met (`.input()` or `.runtime()`), since only
//! there is it known whether the user's request or the run went wrong.

use std::fmt;
use std::process::ExitCode;

/// The exit code of a refused request: bad flags or files, or a start the
/// user asked for that cannot be (a topic already published, an awaited
/// process absent, real-time settings refused).
pub const INPUT_EXIT: u8 = 2;
/// The exit code of a failure after the request was accepted.
pub const RUNTIME_EXIT: u8 = 1;

/// Why a binary stopped: its kind (the exit code) and the error with its
/// context.
#[derive(Debug)]
pub enum Failure {
    /// The user's request is refused: exits [`INPUT_EXIT`].
    Input(anyhow::Error),
    /// The run failed: exits [`RUNTIME_EXIT`].
    Runtime(anyhow::Error),
}

impl Failure {
    /// A refused request.
    pub fn input(error: impl Into<anyhow::Error>) -> Self {
        Self::Input(error.into())
    }

    /// A failed run.
    pub fn runtime(error: impl Into<anyhow::Error>) -> Self {
        Self::Runtime(error.into())
    }

    pub fn exit_code(&self) -> u8 {
        match self {
            Self::Input(_) => INPUT_EXIT,
            Self::Runtime(_) => RUNTIME_EXIT,
        }
    }

    /// The error with its context.
    pub fn error(&self) -> &anyhow::Error {
        match self {
            Self::Input(error) | Self::Runtime(error) => error,
        }
    }

    /// Prints `<binary>: <why>` on stderr and gives the exit code.
    pub fn report(&self, binary: &str) -> ExitCode {
        eprintln!("{binary}: {self}");
        ExitCode::from(self.exit_code())
    }
}

impl fmt::Display for Failure {
    /// The whole chain on one line: `context: cause: root cause`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:#}", self.error())
    }
}

impl std::error::Error for Failure {}

/// Classifies a result's error where it is met.
pub trait Classify<T> {
    /// The error refuses the user's request (exit [`INPUT_EXIT`]).
    fn input(self) -> Result<T, Failure>;
    /// The error fails the run (exit [`RUNTIME_EXIT`]).
    fn runtime(self) -> Result<T, Failure>;
}

impl<T, E: Into<anyhow::Error>> Classify<T> for Result<T, E> {
    fn input(self) -> Result<T, Failure> {
        self.map_err(Failure::input)
    }

    fn runtime(self) -> Result<T, Failure> {
        self.map_err(Failure::runtime)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use anyhow::Context;

    #[derive(Debug, thiserror::Error)]
    #[error("--speed {0}: must be positive")]
    struct BadSpeed(f64);

    #[test]
    fn the_kind_chooses_the_code_and_the_message_keeps_every_cause() {
        let refused: Result<(), _> = Err(BadSpeed(-1.0));
        let failure = refused.context("cannot start").input().unwrap_err();
        assert_eq!(failure.exit_code(), INPUT_EXIT);
        assert_eq!(
            failure.to_string(),
            "cannot start: --speed -1: must be positive"
        );
        assert!(failure.error().downcast_ref::<BadSpeed>().is_some());

        let failed: Result<(), _> = Err(std::io::Error::other("disk full"));
        let failure = failed.context("writing out.json").runtime().unwrap_err();
        assert_eq!(failure.exit_code(), RUNTIME_EXIT);
        assert_eq!(failure.to_string(), "writing out.json: disk full");
    }
}
