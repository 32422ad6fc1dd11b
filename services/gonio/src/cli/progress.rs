//! A spinner with the elapsed time for a long stage of a command, on stderr (drawn only when
//! stderr is a terminal, so scripts and `--json` output see nothing of it).

use indicatif::{ProgressBar, ProgressStyle};
use std::time::Duration;

/// A ticking spinner saying what runs; finish it with `finish_and_clear`.
pub fn spinner(what: impl Into<String>) -> ProgressBar {
    let bar = ProgressBar::new_spinner();
    bar.set_style(
        ProgressStyle::with_template("{spinner} {elapsed} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_spinner()),
    );
    bar.set_message(what.into());
    bar.enable_steady_tick(Duration::from_millis(120));
    bar
}
