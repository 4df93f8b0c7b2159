//! The one error type of `srxcan`: every command returns it, `main` prints
//! it as one line (`srxcan: ...`) and takes the exit status from it.

use srx_driver::cli::OutputError;
use std::io;
use std::process::ExitCode;

/// Why a command ended early.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The reader of standard output went away (`srxcan decode log | head`):
    /// no error to report, the output just ends and the exit status is 0.
    #[error("standard output was closed")]
    OutputClosed,
    /// Standard output could not be written (a full disk): exit 1.
    #[error("cannot write to standard output: {0}")]
    Output(#[source] io::Error),
    /// Anything else: the one line that names the file or bus and the
    /// remedy, exit 1.
    #[error("{0}")]
    Failed(String),
}

impl Error {
    /// The exit status that ends the run: 0 for a closed stdout, 1 otherwise.
    pub fn exit_code(&self) -> ExitCode {
        match self {
            Error::OutputClosed => ExitCode::SUCCESS,
            Error::Output(_) | Error::Failed(_) => ExitCode::FAILURE,
        }
    }
}

impl Error {
    /// A write to standard output that failed: a closed pipe is
    /// [`Error::OutputClosed`], any other error [`Error::Output`].
    pub fn stdout(e: io::Error) -> Self {
        OutputError::from(e).into()
    }
}

impl From<String> for Error {
    fn from(message: String) -> Self {
        Error::Failed(message)
    }
}

impl From<&str> for Error {
    fn from(message: &str) -> Self {
        Error::Failed(message.to_owned())
    }
}

impl From<OutputError> for Error {
    fn from(e: OutputError) -> Self {
        match e {
            OutputError::Closed => Error::OutputClosed,
            OutputError::Io(e) => Error::Output(e),
        }
    }
}

/// The result of a command.
pub type Result<T, E = Error> = std::result::Result<T, E>;
