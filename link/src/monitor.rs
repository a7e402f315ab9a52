//! Heartbeat-based liveness of a MAVLink peer, sans-IO.

use std::time::Duration;

/// A change in the peer's liveness.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkEvent {
    /// First heartbeat ever.
    Connected,
    /// Heartbeats resumed after a loss.
    Recovered { after: Duration },
    /// No heartbeat for the timeout.
    Lost { silent_for: Duration },
}

#[derive(Debug, Clone)]
pub struct HeartbeatMonitor {
    timeout: Duration,
    last: Option<Duration>,
    lost_at: Option<Duration>,
    losses: u64,
}

impl HeartbeatMonitor {
    pub fn new(timeout: Duration) -> Self {
        Self {
            timeout,
            last: None,
            lost_at: None,
            losses: 0,
        }
    }

    /// True while heartbeats are arriving.
    pub fn alive(&self) -> bool {
        self.last.is_some() && self.lost_at.is_none()
    }

    pub fn losses(&self) -> u64 {
        self.losses
    }

    pub fn last_heartbeat(&self) -> Option<Duration> {
        self.last
    }

    pub fn on_heartbeat(&mut self, now: Duration) -> Option<LinkEvent> {
        let first = self.last.is_none();
        self.last = Some(now);
        if first {
            return Some(LinkEvent::Connected);
        }
        self.lost_at.take().map(|at| LinkEvent::Recovered {
            after: now.saturating_sub(at),
        })
    }

    pub fn poll(&mut self, now: Duration) -> Option<LinkEvent> {
        let last = self.last?;
        let silent_for = now.saturating_sub(last);
        if self.lost_at.is_none() && silent_for >= self.timeout {
            self.lost_at = Some(now);
            self.losses += 1;
            return Some(LinkEvent::Lost { silent_for });
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loss_and_recovery_without_restart() {
        let s = Duration::from_secs;
        let mut m = HeartbeatMonitor::new(s(3));
        assert_eq!(m.poll(s(10)), None, "never heard: nothing to lose");
        assert_eq!(m.on_heartbeat(s(11)), Some(LinkEvent::Connected));
        assert_eq!(m.on_heartbeat(s(12)), None);
        assert_eq!(m.poll(s(14)), None);
        assert_eq!(m.poll(s(15)), Some(LinkEvent::Lost { silent_for: s(3) }));
        assert!(!m.alive());
        assert_eq!(m.poll(s(16)), None, "reported once");
        assert_eq!(
            m.on_heartbeat(s(20)),
            Some(LinkEvent::Recovered { after: s(5) })
        );
        assert!(m.alive());
        assert_eq!(m.losses(), 1);
    }
}
