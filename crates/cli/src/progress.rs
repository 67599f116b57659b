//! indicatif progress bars behind the pipeline's `Reporter` and the stages' `Progress`.

use asfm_pipeline::{Reporter, StageName, StageOutcome};
use asfm_types::Progress;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::sync::Mutex;
use std::time::Instant;

/// One bar at a time: stages report units of work one after another. Each phase's wall time
/// (from its `start` to its `finish` or the next `start`) is logged at `-vv` (debug), so a
/// run's profile by phase is `asfm run -vv` (docs/method/merge.md uses it).
pub struct Bars {
    bar: Mutex<Option<ProgressBar>>,
    phase: Mutex<Option<(String, Instant)>>,
    quiet: bool,
}

impl Bars {
    /// Logs the running phase's time and starts `next` (none: ends it).
    fn phase(&self, next: Option<&str>) {
        if let Ok(mut slot) = self.phase.lock() {
            if let Some((name, t0)) = slot.take() {
                tracing::debug!("phase {name}: {:.3} s", t0.elapsed().as_secs_f64());
            }
            *slot = next.map(|n| (n.to_string(), Instant::now()));
        }
    }
}

impl Bars {
    pub fn new(quiet: bool) -> Self {
        Self {
            bar: Mutex::new(None),
            phase: Mutex::new(None),
            quiet,
        }
    }
}

impl Progress for Bars {
    fn start(&self, what: &str, total: u64) {
        self.phase(Some(what));
        if self.quiet {
            return;
        }
        let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
        bar.set_style(
            ProgressStyle::with_template("{prefix:>24} [{bar:30}] {pos}/{len} {msg} ({elapsed})")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        bar.set_prefix(what.to_string());
        if let Ok(mut slot) = self.bar.lock()
            && let Some(old) = slot.replace(bar)
        {
            old.finish_and_clear();
        }
    }
    fn advance(&self, steps: u64) {
        if let Ok(slot) = self.bar.lock()
            && let Some(b) = slot.as_ref()
        {
            b.inc(steps);
        }
    }
    fn message(&self, text: &str) {
        if let Ok(slot) = self.bar.lock()
            && let Some(b) = slot.as_ref()
        {
            b.set_message(text.to_string());
        }
    }
    fn finish(&self) {
        self.phase(None);
        if let Ok(mut slot) = self.bar.lock()
            && let Some(b) = slot.take()
        {
            b.finish_and_clear();
        }
    }
}

impl Reporter for Bars {
    fn progress(&self, _stage: StageName) -> &dyn Progress {
        self
    }
    fn finished(&self, outcome: &StageOutcome) {
        self.finish();
        tracing::info!(
            "{:<10} {:<8} {:>8.2} s",
            outcome.stage.as_str(),
            outcome.status.as_str(),
            outcome.time_s
        );
    }
}
