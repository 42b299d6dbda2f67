//! The warnings of the item that is running, for its report: printed as `warning: MESSAGE` as
//! ever, and kept until the report takes them. The engines' GPU-failure notices arrive through
//! plain function pointers (no state to carry), hence one list for the process.

use std::sync::Mutex;

/// Warnings printed since the last [`take_warnings`].
static WARNINGS: Mutex<Vec<String>> = Mutex::new(Vec::new());

/// Prints `warning: MESSAGE` on stderr and keeps it for the running item's report.
pub fn warn(message: &str) {
    eprintln!("warning: {message}");
    // A poisoned lock only means another thread panicked while pushing; the list is still fine.
    let mut w = WARNINGS.lock().unwrap_or_else(|e| e.into_inner());
    w.push(message.to_owned());
}

/// The warnings kept since the last call.
pub fn take_warnings() -> Vec<String> {
    let mut w = WARNINGS.lock().unwrap_or_else(|e| e.into_inner());
    std::mem::take(&mut *w)
}
