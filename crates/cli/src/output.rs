//! What every command shares: the global flags and writing to stdout without panicking on a
//! closed pipe.

use std::fmt::Display;
use std::io::Write;

/// The global flags of a run.
#[derive(Debug, Clone, Copy, Default)]
pub struct Ctx {
    /// Print one JSON object on stdout instead of human text.
    pub json: bool,
    /// No progress bars.
    pub quiet: bool,
}

impl Ctx {
    /// Prints one line of human text (nothing with `--json`), flushed at once so that a reader of
    /// the pipe sees it immediately. Write errors (a closed pipe) are ignored.
    pub fn say(&self, line: impl Display) {
        if !self.json {
            let mut out = std::io::stdout().lock();
            let _ = writeln!(out, "{line}");
            let _ = out.flush();
        }
    }
}

/// Prints `value` as one line of JSON on stdout (write errors ignored).
pub fn print_json(value: &serde_json::Value) {
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{value}");
    let _ = out.flush();
}

/// Prints `topomap: error: <message>` on stderr (write errors ignored).
pub fn print_error(message: impl Display) {
    let mut err = std::io::stderr().lock();
    let _ = writeln!(err, "topomap: error: {message}");
}
