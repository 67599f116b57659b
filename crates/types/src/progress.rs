//! Progress reporting from inside a stage, without printing (ripgrep's `Sink` idea).

/// Receives progress from a stage. Implementations must be cheap and thread-safe: stages call
/// [`Progress::advance`] from rayon workers. The CLI maps it to an indicatif bar.
pub trait Progress: Sync {
    /// A unit of work of `total` steps named `what` begins.
    fn start(&self, what: &str, total: u64) {
        let _ = (what, total);
    }
    /// `steps` more steps are done.
    fn advance(&self, steps: u64) {
        let _ = steps;
    }
    /// A short status line (e.g. the current cost of an optimizer).
    fn message(&self, text: &str) {
        let _ = text;
    }
    /// The unit of work begun by the last [`Progress::start`] has ended.
    fn finish(&self) {}
}

/// A [`Progress`] that ignores everything (the default for library callers and tests).
#[derive(Debug, Clone, Copy, Default)]
pub struct NoProgress;

impl Progress for NoProgress {}
