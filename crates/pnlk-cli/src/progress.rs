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

fn target() -> ProgressDrawTarget {
    if std::io::stderr().is_terminal() {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    }
}
