//! Refusals as log lines that cannot flood: at most one line per reason per interval, each saying
//! how many of that reason went unlogged since the last one (sans-IO: the caller passes the clock
//! and writes the line). Every refusal is still counted where it happens ([`crate::CodecStats`],
//! the guidance counters); this only bounds what reaches the log, so a sender spraying refused
//! frames costs the flight loop a counter increment, not a synchronous write per frame.

use std::collections::BTreeMap;
use std::time::Duration;

/// The default interval between two lines of one reason.
pub const REFUSAL_LOG_INTERVAL: Duration = Duration::from_secs(10);

#[derive(Debug, Clone, Copy)]
struct Slot {
    last_line: Duration,
    unlogged: u64,
}

/// Rate limit for refusal lines, by reason.
#[derive(Debug, Clone)]
pub struct RefusalLog {
    interval: Duration,
    slots: BTreeMap<&'static str, Slot>,
}

impl Default for RefusalLog {
    fn default() -> Self {
        Self::new(REFUSAL_LOG_INTERVAL)
    }
}

impl RefusalLog {
    pub fn new(interval: Duration) -> Self {
        Self {
            interval,
            slots: BTreeMap::new(),
        }
    }

    /// Notes one refusal of `reason` at `now`. `Some(n)` when a line is due: the caller logs
    /// this refusal and that `n` more of the reason were refused, unlogged, since the last line.
    /// `None`: counted, not logged.
    pub fn note(&mut self, now: Duration, reason: &'static str) -> Option<u64> {
        match self.slots.get_mut(reason) {
            Some(s) if now.saturating_sub(s.last_line) < self.interval => {
                s.unlogged += 1;
                None
            }
            Some(s) => {
                let n = s.unlogged;
                *s = Slot {
                    last_line: now,
                    unlogged: 0,
                };
                Some(n)
            }
            None => {
                self.slots.insert(
                    reason,
                    Slot {
                        last_line: now,
                        unlogged: 0,
                    },
                );
                Some(0)
            }
        }
    }

    /// The refusals noted but not yet logged, by reason.
    pub fn unlogged(&self) -> impl Iterator<Item = (&'static str, u64)> + '_ {
        self.slots
            .iter()
            .filter(|(_, s)| s.unlogged > 0)
            .map(|(r, s)| (*r, s.unlogged))
    }
}

/// " (and N more since the last line)" for a line [`RefusalLog::note`] allowed, or "".
pub fn more_since(n: u64) -> String {
    if n == 0 {
        String::new()
    } else {
        format!(" (and {n} more since the last line)")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flood_gives_one_line_per_reason_per_interval_and_loses_no_count() {
        let mut log = RefusalLog::new(Duration::from_secs(10));
        let mut lines = 0;
        let mut reported = 0;
        // 8 s of 50 000 refused frames a second of one reason, and a few of another.
        for i in 0..400_000u64 {
            let now = Duration::from_micros(i * 20);
            if let Some(n) = log.note(now, "bad_signature") {
                lines += 1;
                reported += 1 + n;
            }
            if i % 100_000 == 0 && log.note(now, "replayed").is_some() {
                lines += 1;
            }
        }
        assert_eq!(lines, 2, "one line for each reason");
        let unlogged: u64 = log.unlogged().map(|(_, n)| n).sum();
        assert_eq!(reported + unlogged, 400_000 + 3);
        // After the interval the next refusal is logged, with the count it stood for.
        assert_eq!(
            log.note(Duration::from_secs(11), "bad_signature"),
            Some(399_999)
        );
        assert_eq!(more_since(0), "");
        assert_eq!(more_since(5), " (and 5 more since the last line)");
    }
}
