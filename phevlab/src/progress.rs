//! Progress on standard error for long work (a γ sweep, `bench dp`, a large grid): a bar with an
//! estimate of the time left where the work is counted in steps, a spinner with the elapsed time
//! (and the expected duration, when known) where it is one call. Both are drawn only when
//! standard error is a terminal (indicatif hides them otherwise), so logs and tests stay clean.

use std::time::Duration;

use indicatif::{ProgressBar, ProgressStyle};

/// A bar over `steps` counted steps, with elapsed time and an estimate of what is left.
pub fn bar(steps: u64, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(steps);
    if let Ok(style) = ProgressStyle::with_template(
        "{msg} [{bar:30}] {pos}/{len}  {elapsed_precise} elapsed, about {eta} left",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_message(what.to_owned());
    bar
}

/// A spinner for one long call, with the elapsed time.
pub fn spinner(what: &str) -> ProgressBar {
    let spinner = ProgressBar::new_spinner();
    if let Ok(style) = ProgressStyle::with_template("{spinner} {msg}  {elapsed_precise}") {
        spinner.set_style(style);
    }
    spinner.set_message(what.to_owned());
    spinner.enable_steady_tick(Duration::from_millis(200));
    spinner
}
