//! PX4 runs one mavlink instance per link: SITL instance i has the onboard link (UDP 14580 + i →
//! 14540 + i, "onboard" stream rates) and the GCS link (18570 + i → 14550, "normal" rates). Each
//! instance has its own stream scheduler, its own idea of whether a GCS is connected (STATUSTEXT
//! goes only where one is) and its own queue of log messages; the vehicle behind them is one.

use super::streams::{GCS_STREAMS, Scheduler};
use mavlink::dialects::common::MavMessage;
use std::time::Duration;

/// Which of a vehicle's links a message came in on or goes out of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Link {
    /// The companion computer's link (PX4 SITL: UDP 14580 + i, streaming to 14540 + i).
    Onboard,
    /// The ground station's link (PX4 SITL: UDP 18570 + i, streaming to 14550).
    Gcs,
}

impl Link {
    pub const ALL: [Link; 2] = [Link::Onboard, Link::Gcs];

    pub(crate) fn index(self) -> usize {
        match self {
            Link::Onboard => 0,
            Link::Gcs => 1,
        }
    }
}

/// One mavlink instance's state.
#[derive(Debug, Clone)]
pub(crate) struct LinkState {
    pub sched: Scheduler,
    /// STATUSTEXTs queued for the next [`super::Vehicle::streams_on`].
    pub outbox: Vec<MavMessage>,
    /// When a GCS heartbeat (MAV_TYPE_GCS) was last heard on this link.
    pub gcs_heard_at: Option<Duration>,
}

/// At most this many queued STATUSTEXT frames per link (PX4's log queue is finite too); a link
/// nobody drains (a sans-IO user that reads only the onboard link) drops the oldest.
const OUTBOX_MAX: usize = 64;

impl LinkState {
    /// Queues `texts`, skipping frames already queued (same text id and chunk).
    pub fn queue(&mut self, texts: &[MavMessage]) {
        for m in texts {
            let MavMessage::STATUSTEXT(t) = m else {
                continue;
            };
            let queued = self.outbox.iter().any(|q| {
                matches!(q, MavMessage::STATUSTEXT(o) if o.id == t.id && o.chunk_seq == t.chunk_seq)
            });
            if !queued {
                self.outbox.push(m.clone());
            }
        }
        if self.outbox.len() > OUTBOX_MAX {
            let drop = self.outbox.len() - OUTBOX_MAX;
            self.outbox.drain(..drop);
        }
    }

    pub fn onboard(attitude_hz: f64) -> Self {
        Self::with(Scheduler::new(attitude_hz))
    }

    pub fn gcs() -> Self {
        Self::with(Scheduler::from_rates(&GCS_STREAMS))
    }

    fn with(sched: Scheduler) -> Self {
        Self {
            sched,
            outbox: Vec::new(),
            gcs_heard_at: None,
        }
    }
}
