//! Progress bars (indicatif) for long steps, silenced by a quiet flag.

use indicatif::{ProgressBar, ProgressStyle};

/// Makes progress bars on stderr, or hidden ones when quiet.
#[derive(Debug, Clone, Copy, Default)]
pub struct Progress {
    /// No bars at all.
    pub quiet: bool,
}

impl Progress {
    /// A progress reporter; `quiet` hides every bar.
    pub fn new(quiet: bool) -> Progress {
        Progress { quiet }
    }

    /// A bar of `len` steps labelled `message` (hidden when quiet or when stderr is not a
    /// terminal, as indicatif decides).
    pub fn bar(&self, len: u64, message: &str) -> ProgressBar {
        if self.quiet {
            return ProgressBar::hidden();
        }
        let bar = ProgressBar::new(len);
        if let Ok(style) = ProgressStyle::with_template(
            "{msg:>12} [{bar:32}] {pos}/{len} {elapsed_precise} eta {eta}",
        ) {
            bar.set_style(style.progress_chars("=> "));
        }
        bar.set_message(message.to_string());
        bar
    }
}
