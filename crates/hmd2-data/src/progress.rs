//! Progress reporting: the builder says what it is doing through a [`Progress`], so a
//! command-line tool can draw progress bars and print lines while a library user passes
//! [`NoProgress`].

/// Receives the progress of a long operation (dataset build, tensor export, evaluation).
///
/// Work happens in stages (`begin` … `advance`* … `finish`); items of a stage may finish on
/// worker threads, so implementations are `Send` (calls are serialised by the caller). Every
/// method has an empty default.
pub trait Progress: Send {
    /// A stage of `total` items starts; `label` names it (`sequences`, `tensors/train`, a model).
    fn begin(&mut self, label: &str, total: usize) {
        let _ = (label, total);
    }
    /// One more item of the current stage is done.
    fn advance(&mut self) {}
    /// The current stage is done.
    fn finish(&mut self) {}
    /// A line of information for the user (what a command-line tool prints on stdout).
    fn info(&mut self, line: &str) {
        let _ = line;
    }
    /// A problem that does not stop the work (what a command-line tool prints on stderr).
    fn warn(&mut self, line: &str) {
        let _ = line;
    }
}

/// A [`Progress`] that ignores everything.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoProgress;

impl Progress for NoProgress {}

/// Shares one `&mut dyn Progress` between rayon workers: `advance` from any thread.
pub(crate) struct Shared<'a>(std::sync::Mutex<&'a mut dyn Progress>);

impl<'a> Shared<'a> {
    pub(crate) fn new(p: &'a mut dyn Progress) -> Self {
        Self(std::sync::Mutex::new(p))
    }

    pub(crate) fn advance(&self) {
        // A panicked worker poisons the lock; progress is cosmetic, so carry on with its value.
        self.0.lock().unwrap_or_else(|e| e.into_inner()).advance();
    }
}
