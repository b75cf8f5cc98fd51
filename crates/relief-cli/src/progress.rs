//! Progress bars on stderr for the library's progress reports.
//!
//! Nothing is drawn during the first second of a run (short runs stay
//! quiet) nor when stderr is not a terminal (indicatif hides itself then);
//! `-q` creates no bars at all. Worker threads count finished units in an
//! atomic, and the bar is redrawn only each 1/200 of a stage: per chunk,
//! not per item.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// One bar that follows the pipeline's stages.
pub struct Bars {
    bar: ProgressBar,
    started: Instant,
    shown: AtomicBool,
    done: AtomicU64,
    step: AtomicU64,
    stage: Mutex<&'static str>,
}

impl Bars {
    pub fn new() -> Bars {
        let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::hidden());
        Bars {
            bar,
            started: Instant::now(),
            shown: AtomicBool::new(false),
            done: AtomicU64::new(0),
            step: AtomicU64::new(1),
            stage: Mutex::new(""),
        }
    }

    /// Draws from now on, once the run has lasted a second.
    fn show_if_slow(&self) {
        if !self.shown.load(Ordering::Relaxed) && self.started.elapsed() > Duration::from_secs(1) {
            self.shown.store(true, Ordering::Relaxed);
            self.bar.set_draw_target(ProgressDrawTarget::stderr());
            self.bar.enable_steady_tick(Duration::from_millis(120));
        }
    }
}

impl Drop for Bars {
    /// Clears the bar, so the summary or an error starts a clean line.
    fn drop(&mut self) {
        self.bar.finish_and_clear();
    }
}

impl relief::progress::Progress for Bars {
    fn stage(&self, name: &'static str, total: u64) {
        if let Ok(mut stage) = self.stage.lock() {
            *stage = name;
        }
        self.done.store(0, Ordering::Relaxed);
        self.step.store((total / 200).max(1), Ordering::Relaxed);
        let template = match total {
            0 => "{spinner} {msg} {elapsed}",
            _ => "{spinner} {msg:<13} [{bar:40}] {percent:>3}% {elapsed}",
        };
        self.bar.set_style(ProgressStyle::with_template(template).expect("a valid template").progress_chars("=> "));
        self.bar.set_length(total);
        self.bar.set_position(0);
        self.bar.set_message(name);
        self.show_if_slow();
    }

    fn advance(&self, n: u64) {
        let before = self.done.fetch_add(n, Ordering::Relaxed);
        let step = self.step.load(Ordering::Relaxed);
        if (before + n) / step != before / step {
            self.bar.set_position(before + n);
            self.show_if_slow();
        }
    }
}
