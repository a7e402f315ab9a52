//! A network impairment core (sans-IO), for chaos runs on any UDP link: loss, added latency
//! with jitter, duplication, reordering and a cut for a window of time. The relay and
//! `laei impair` (a UDP proxy) feed it datagrams with the time they arrived and send what it
//! releases when it is due, so tests drive it on a virtual clock.
//!
//! Per datagram, in order: inside a cut window it is dropped; otherwise it is lost with
//! probability `loss`; a survivor is delivered after `latency ± U(0, jitter)`, plus
//! `reorder_delay` with probability `reorder` (so later datagrams overtake it), and a second
//! copy follows with probability `duplicate`. The random stream is seeded, so a run repeats.

use std::collections::BinaryHeap;
use std::time::Duration;

/// What to do to the traffic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImpairParams {
    /// Probability a datagram is dropped, in `[0, 1]`.
    pub loss: f64,
    pub latency: Duration,
    /// Half-width of the uniform jitter added to `latency` (never below zero in total).
    pub jitter: Duration,
    /// Probability a datagram is delivered twice, in `[0, 1]`.
    pub duplicate: f64,
    /// Probability a datagram is held back by `reorder_delay`, in `[0, 1]`.
    pub reorder: f64,
    pub reorder_delay: Duration,
    /// Drop everything from `start` for `length` (times on the caller's clock).
    pub cut: Option<(Duration, Duration)>,
}

impl Default for ImpairParams {
    fn default() -> Self {
        Self {
            loss: 0.0,
            latency: Duration::ZERO,
            jitter: Duration::ZERO,
            duplicate: 0.0,
            reorder: 0.0,
            reorder_delay: Duration::from_millis(50),
            cut: None,
        }
    }
}

impl ImpairParams {
    /// Names the first bad field.
    pub fn validate(&self) -> Result<(), String> {
        for (name, p) in [
            ("loss", self.loss),
            ("duplicate", self.duplicate),
            ("reorder", self.reorder),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return Err(format!("{name} = {p}: must be a probability in [0, 1]"));
            }
        }
        Ok(())
    }

    /// Nothing to do: datagrams pass at once.
    pub fn is_clear(&self) -> bool {
        self.loss == 0.0
            && self.latency.is_zero()
            && self.jitter.is_zero()
            && self.duplicate == 0.0
            && self.reorder == 0.0
            && self.cut.is_none()
    }
}

/// Counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ImpairStats {
    pub received: u64,
    pub lost: u64,
    pub cut: u64,
    pub duplicated: u64,
    pub reordered: u64,
    pub delivered: u64,
}

#[derive(Debug, PartialEq, Eq)]
struct Pending<T> {
    due: Duration,
    seq: u64,
    item: T,
}

impl<T: Eq> Ord for Pending<T> {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        // Earliest due first (BinaryHeap is a max-heap), then arrival order.
        o.due.cmp(&self.due).then(o.seq.cmp(&self.seq))
    }
}

impl<T: Eq> PartialOrd for Pending<T> {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}

/// The impairment of one direction (or of a whole relay): `T` is whatever the caller needs to
/// send the datagram on (bytes and destination).
#[derive(Debug)]
pub struct Impairment<T> {
    params: ImpairParams,
    rng: u64,
    seq: u64,
    queue: BinaryHeap<Pending<T>>,
    stats: ImpairStats,
}

impl<T: Clone + Eq> Impairment<T> {
    pub fn new(params: ImpairParams, seed: u64) -> Self {
        Self {
            params,
            rng: seed ^ 0x9E37_79B9_7F4A_7C15,
            seq: 0,
            queue: BinaryHeap::new(),
            stats: ImpairStats::default(),
        }
    }

    pub fn stats(&self) -> ImpairStats {
        self.stats
    }

    #[cfg(test)]
    pub fn params(&self) -> &ImpairParams {
        &self.params
    }

    /// A uniform draw in [0, 1) (splitmix64).
    fn uniform(&mut self) -> f64 {
        self.rng = self.rng.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.rng;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }

    fn delay(&mut self) -> Duration {
        let p = self.params;
        let j = p.jitter.as_secs_f64() * (2.0 * self.uniform() - 1.0);
        let mut d = (p.latency.as_secs_f64() + j).max(0.0);
        if p.reorder > 0.0 && self.uniform() < p.reorder {
            self.stats.reordered += 1;
            d += p.reorder_delay.as_secs_f64();
        }
        Duration::from_secs_f64(d)
    }

    fn push(&mut self, due: Duration, item: T) {
        self.seq += 1;
        self.queue.push(Pending {
            due,
            seq: self.seq,
            item,
        });
    }

    /// A datagram arrived at `now`.
    pub fn submit(&mut self, now: Duration, item: T) {
        self.stats.received += 1;
        if let Some((start, len)) = self.params.cut
            && now >= start
            && now < start + len
        {
            self.stats.cut += 1;
            return;
        }
        if self.params.loss > 0.0 && self.uniform() < self.params.loss {
            self.stats.lost += 1;
            return;
        }
        let d = self.delay();
        if self.params.duplicate > 0.0 && self.uniform() < self.params.duplicate {
            self.stats.duplicated += 1;
            let d2 = self.delay();
            self.push(now + d2, item.clone());
        }
        self.push(now + d, item);
    }

    /// When the next datagram is due, if any.
    pub fn next_due(&self) -> Option<Duration> {
        self.queue.peek().map(|p| p.due)
    }

    /// Every datagram due by `now`, in due order.
    pub fn release(&mut self, now: Duration) -> Vec<T> {
        let mut out = Vec::new();
        while self.queue.peek().is_some_and(|p| p.due <= now) {
            if let Some(p) = self.queue.pop() {
                out.push(p.item);
            }
        }
        self.stats.delivered += out.len() as u64;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(t: u64) -> Duration {
        Duration::from_millis(t)
    }

    #[test]
    fn a_clear_link_passes_everything_at_once_in_order() {
        let mut i: Impairment<u32> = Impairment::new(ImpairParams::default(), 1);
        assert!(i.params().is_clear());
        for k in 0..10 {
            i.submit(ms(5), k);
        }
        assert_eq!(i.release(ms(5)), (0..10).collect::<Vec<_>>());
        assert_eq!(i.next_due(), None);
    }

    #[test]
    fn loss_latency_jitter_duplication_and_reordering_do_what_they_say() {
        let p = ImpairParams {
            loss: 0.2,
            latency: ms(200),
            jitter: ms(20),
            duplicate: 0.05,
            reorder: 0.1,
            reorder_delay: ms(50),
            cut: None,
        };
        let mut i: Impairment<u32> = Impairment::new(p, 7);
        let n = 20_000u32;
        for k in 0..n {
            i.submit(ms(u64::from(k)), k);
        }
        // Nothing before the latency less the jitter.
        assert!(i.next_due().expect("queued") >= ms(180));
        let mut got = Vec::new();
        let mut t = 0;
        while i.next_due().is_some() {
            t += 1;
            for k in i.release(ms(t)) {
                // Sent at k ms, delivered within [k + 180, k + 270] ms.
                assert!(
                    t >= u64::from(k) + 180 && t <= u64::from(k) + 271,
                    "{k} at {t}"
                );
                got.push(k);
            }
        }
        let s = i.stats();
        let lost = f64::from(u32::try_from(s.lost).expect("fits")) / f64::from(n);
        assert!((lost - 0.2).abs() < 0.015, "{lost}");
        let dup = s.duplicated as f64 / (f64::from(n) - s.lost as f64);
        assert!((dup - 0.05).abs() < 0.01, "{dup}");
        assert_eq!(got.len() as u64, s.delivered);
        assert_eq!(s.delivered, u64::from(n) - s.lost + s.duplicated);
        assert!(got.windows(2).any(|w| w[1] < w[0]), "some overtaking");
    }

    #[test]
    fn a_cut_drops_everything_inside_its_window_only() {
        let p = ImpairParams {
            cut: Some((ms(100), ms(50))),
            ..ImpairParams::default()
        };
        let mut i: Impairment<u64> = Impairment::new(p, 3);
        for t in 0..300 {
            i.submit(ms(t), t);
        }
        let got = i.release(ms(300));
        assert_eq!(got.len(), 250);
        assert!(got.iter().all(|t| !(100..150).contains(t)));
        assert_eq!(i.stats().cut, 50);
    }

    #[test]
    fn bad_probabilities_are_named() {
        let p = ImpairParams {
            loss: 1.5,
            ..ImpairParams::default()
        };
        assert!(p.validate().expect_err("bad").starts_with("loss = 1.5"));
        let p = ImpairParams {
            reorder: f64::NAN,
            ..ImpairParams::default()
        };
        assert!(p.validate().expect_err("bad").starts_with("reorder"));
    }
}
