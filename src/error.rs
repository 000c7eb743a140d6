//! Typed library errors. The command layer adds context with `anyhow`.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("unknown {kind} '{name}'; valid: {valid}")]
    UnknownName {
        kind: &'static str,
        name: String,
        valid: String,
    },
    #[error("{0}")]
    Config(String),
    #[error("cannot read {path}: {source}{}", io_advice(source, false))]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot write {path}: {source}{}", io_advice(source, true))]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("checkpoint {path}: {msg}")]
    Checkpoint { path: PathBuf, msg: String },
    /// A checkpoint whose bytes are not what smode wrote: `what` says how it was detected.
    #[error(
        "checkpoint {path} is {what}: it was torn by a crash or edited; {}",
        corrupted_advice(path)
    )]
    Corrupted { path: PathBuf, what: String },
    #[error("physics fault in {env}: {msg}")]
    Physics { env: String, msg: String },
    #[error("training diverged: {0}")]
    Diverged(String),
    /// SIGINT or SIGTERM: the run stopped after finishing its current step and writing a
    /// checkpoint that `smode train --resume` continues from.
    #[error(
        "interrupted at step {step}; checkpoint written to {}; continue with: smode train --resume {}",
        checkpoint.display(),
        run.display()
    )]
    Interrupted {
        step: u64,
        checkpoint: PathBuf,
        run: PathBuf,
    },
    /// SIGINT or SIGTERM during `smode ablate`: finished runs keep their results, runs in
    /// progress continue from the checkpoint they wrote when the next invocation runs them.
    #[error(
        "interrupted with {done} of {total} runs finished (kept in {}); run the same command again to continue",
        out.display()
    )]
    GridInterrupted {
        done: usize,
        total: usize,
        out: PathBuf,
    },
    #[error("tensor error: {0}")]
    Candle(#[from] candle_core::Error),
    #[error("csv error: {0}")]
    Csv(#[from] csv::Error),
}

pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    pub fn config(msg: impl Into<String>) -> Self {
        Error::Config(msg.into())
    }
}

/// What to do about a corrupted checkpoint: the run's other checkpoint is usually intact, and
/// `eval` and `fluctuation` read either (`--checkpoint`); a resume needs `last`.
fn corrupted_advice(path: &std::path::Path) -> &'static str {
    if path.file_stem().is_some_and(|s| s == "best") {
        "use last.safetensors instead (--checkpoint last with eval or fluctuation), or retrain"
    } else {
        "best.safetensors is usually intact: use it with eval or fluctuation (--checkpoint best); to train on, retrain"
    }
}

/// The fix for the common file errors, after the system's own words.
fn io_advice(e: &std::io::Error, writing: bool) -> &'static str {
    use std::io::ErrorKind as K;
    match (e.kind(), writing) {
        (K::PermissionDenied, true) => "; make the folder writable, or write elsewhere",
        (K::PermissionDenied, false) => "; make the file readable to this user",
        (K::NotFound, true) => "; create its folder first, or write elsewhere",
        (K::NotFound, false) => "; check the path",
        (K::IsADirectory, _) => "; a directory stands where a file belongs: move it away",
        (K::NotADirectory, _) => "; a file stands where a folder belongs: move it away",
        (K::AlreadyExists, true) => {
            "; something already stands there (a file, or a link to nowhere): move it away"
        }
        (K::InvalidFilename, _) => "; a name in the path is too long or not allowed: shorten it",
        (K::StorageFull, _) => "; free some disk space and run the command again",
        _ => "",
    }
}
