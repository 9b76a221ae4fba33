//! At most one report a second of a repeated condition, with the count of those suppressed:
//! the loop's log lines, and the record's events told from the same samples, so a flood of bad
//! input fills neither the log nor the record.

/// The reports of one repeated condition.
#[derive(Debug, Clone, Copy, Default)]
pub struct Throttle {
    last_ns: Option<u64>,
    suppressed: u64,
}

impl Throttle {
    /// Whether to report at `now_ns`; if so, also how many occurrences were suppressed before.
    pub fn admit(&mut self, now_ns: u64) -> Option<u64> {
        if self.last_ns.is_some_and(|last| now_ns.saturating_sub(last) < 1_000_000_000) {
            self.suppressed += 1;
            return None;
        }
        self.last_ns = Some(now_ns);
        Some(std::mem::take(&mut self.suppressed))
    }
}
