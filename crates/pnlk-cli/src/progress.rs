//! Progress bars on long work: one indicatif bar on standard error, shown only on a terminal
//! (hidden when the output is piped or logged, so logs stay clean).

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;

/// A bar over `total` steps of work, labelled `what` (e.g. "pairs").
pub fn bar(total: usize, what: &str) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(Some(total as u64), target());
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{{prefix}} {{bar:32}} {{pos}}/{{len}} {what} · {{elapsed}} elapsed, {{eta}} left {{msg}}"
        ))
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar
}

/// A bar labelled `what` and the callback that moves it, `(done, total)`, for library work
/// that knows its total only once it starts.
pub fn counter(what: &str) -> (ProgressBar, impl Fn(usize, usize) + use<>) {
    let shown = bar(0, what);
    let moved = shown.clone();
    (shown, move |done, total| {
        moved.set_length(total as u64);
        moved.set_position(done as u64);
    })
}

fn target() -> ProgressDrawTarget {
    if std::io::stderr().is_terminal() {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    }
}
