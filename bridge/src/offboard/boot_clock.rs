//! PX4's `time_boot_ms` mapped onto the bridge's clock, so that a frame is aged by when PX4 sent
//! it, not by when the bridge got round to reading it.
//!
//! The offset is the smallest `arrival − stamp` seen: the frame that waited least in the socket
//! tells the two clocks apart. Frames read late — a paced read a period after they arrived, a
//! backlog drained after this loop stalled — then look as old as they are. The offset may creep
//! up by 100 ppm of elapsed time, so a PX4 clock a little slower than the bridge's is followed;
//! a stamp that goes backwards means PX4 rebooted and the offset starts over.

use std::time::Duration;

/// How fast the offset may grow (s per s): a crystal is good to tens of ppm.
const DRIFT: f64 = 1e-4;

#[derive(Debug, Clone, Default)]
pub(super) struct BootClock {
    /// `arrival − stamp` in ms, and the (arrival, stamp) it was last updated at.
    offset_ms: Option<f64>,
    last: Option<(Duration, u32)>,
}

impl BootClock {
    /// When a frame stamped `stamp_ms` and handled at `now` was sent, on the bridge's clock
    /// (never later than `now`).
    pub(super) fn sent_at(&mut self, now: Duration, stamp_ms: u32) -> Duration {
        let now_ms = now.as_secs_f64() * 1e3;
        let candidate = now_ms - f64::from(stamp_ms);
        let offset = match (self.offset_ms, self.last) {
            (Some(o), Some((at, stamp))) if stamp_ms >= stamp => {
                let crept = o + DRIFT * now.saturating_sub(at).as_secs_f64() * 1e3;
                crept.min(candidate)
            }
            // First stamp, or PX4 rebooted.
            _ => candidate,
        };
        self.offset_ms = Some(offset);
        self.last = Some((now, stamp_ms));
        let sent_ms = (offset + f64::from(stamp_ms)).clamp(0.0, now_ms);
        Duration::from_secs_f64(sent_ms / 1e3)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(t: u64) -> Duration {
        Duration::from_millis(t)
    }

    #[test]
    fn a_frame_read_late_is_as_old_as_its_stamp_says() {
        let mut c = BootClock::default();
        // PX4 booted 10 s before the bridge's zero; frames arrive within a few ms.
        for k in 0..30u64 {
            let t = 1000 + k * 33;
            let sent = c.sent_at(ms(t + 3), (10_000 + t) as u32);
            assert!(ms(t + 3).saturating_sub(sent) <= ms(3));
        }
        // The loop stalls 5 s; a frame PX4 sent just before the stall is read after it.
        let sent = c.sent_at(ms(7000), 12_000);
        assert!(
            ms(7000).saturating_sub(sent) >= ms(4990),
            "aged {:?}",
            ms(7000).saturating_sub(sent)
        );
    }

    #[test]
    fn follows_a_reboot_and_a_slightly_slow_px4_clock() {
        let mut c = BootClock::default();
        c.sent_at(ms(1000), 50_000);
        // PX4 rebooted: its stamps start again near zero.
        let sent = c.sent_at(ms(2000), 100);
        assert_eq!(sent, ms(2000));
        // PX4's clock runs 50 ppm slow for an hour: frames stay fresh.
        let mut worst = Duration::ZERO;
        for k in 0..3600u64 {
            let now = ms(2000 + k * 1000);
            let stamp = 100 + (k as f64 * 1000.0 * (1.0 - 50e-6)) as u32;
            worst = worst.max(now.saturating_sub(c.sent_at(now, stamp)));
        }
        assert!(worst < ms(20), "{worst:?}");
    }
}
