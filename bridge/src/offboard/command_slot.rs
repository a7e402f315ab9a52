//! The one PX4 command the bridge has in flight (ARM, DISARM, DO_SET_MODE, NAV_LAND, RTL), sans-IO.
//!
//! * **One at a time.** [`CommandSlot::start`] refuses a command while another is in flight
//!   ([`Busy`]); only an operator's abort retires the one in flight, explicitly
//!   ([`CommandSlot::supersede`], logged by the caller), so its late answer is ignored.
//! * **A copy only on fresh evidence.** A command that changes who flies the vehicle must not be
//!   repeated blindly: the ACK of the last copy may be lost *and* a pilot may have taken the
//!   vehicle since, which only PX4's next heartbeat shows. A timed-out copy is resent only once a
//!   heartbeat that arrived after it was sent has been checked by the authority rule (the caller
//!   passes when it last heard one: a bridge that has yielded never polls). ARM is started with
//!   one copy: a resent ARM is another ARM.
//! * Duplicate ACKs (PX4 acknowledged OFFBOARD twice) and ACKs of a retired command are ignored.

use mavlink::dialects::common::{COMMAND_ACK_DATA, COMMAND_LONG_DATA, MavCmd, MavResult};
use std::time::Duration;

/// A command is already in flight: this one was not sent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Busy {
    pub in_flight: MavCmd,
}

/// How a command in flight ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    /// PX4 answered (`result` may be a refusal).
    Answered { command: MavCmd, result: MavResult },
    /// No answer after every copy allowed (or no heartbeat to allow the next one).
    TimedOut { command: MavCmd, copies: u32 },
}

impl Outcome {
    pub fn command(&self) -> MavCmd {
        match self {
            Outcome::Answered { command, .. } | Outcome::TimedOut { command, .. } => *command,
        }
    }

    /// PX4's result; `None` for no answer.
    pub fn result(&self) -> Option<MavResult> {
        match self {
            Outcome::Answered { result, .. } => Some(*result),
            Outcome::TimedOut { .. } => None,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
struct InFlight {
    cmd: COMMAND_LONG_DATA,
    /// When the last copy went out, and the deadline for its answer.
    sent_at: Duration,
    deadline: Duration,
    copies: u32,
    max_copies: u32,
}

/// The slot for the one command in flight.
#[derive(Debug, Clone, PartialEq)]
pub struct CommandSlot {
    in_flight: Option<InFlight>,
    timeout: Duration,
    max_copies: u32,
}

impl CommandSlot {
    /// `timeout` per copy, `max_copies` copies of a command at most (`[px4] command_attempts`).
    pub fn new(timeout: Duration, max_copies: u32) -> Self {
        Self {
            in_flight: None,
            timeout,
            max_copies: max_copies.max(1),
        }
    }

    /// The command in flight.
    pub fn in_flight(&self) -> Option<MavCmd> {
        self.in_flight.as_ref().map(|f| f.cmd.command)
    }

    /// Copies of the command in flight sent so far (0 when none).
    pub fn copies(&self) -> u32 {
        self.in_flight.as_ref().map_or(0, |f| f.copies)
    }

    /// When the command in flight was last sent, and its answer deadline, relative to `now`
    /// (for the model check's state key).
    #[cfg(test)]
    pub fn timing(&self, now: Duration) -> Option<(Duration, Duration)> {
        self.in_flight.as_ref().map(|f| {
            (
                now.saturating_sub(f.sent_at),
                f.deadline.saturating_sub(now),
            )
        })
    }

    /// Starts `cmd` (copies: `None` for the default, `Some(1)` for ARM) and returns the copy to
    /// send, or [`Busy`] while another command is in flight.
    pub fn start(
        &mut self,
        now: Duration,
        mut cmd: COMMAND_LONG_DATA,
        copies: Option<u32>,
    ) -> Result<COMMAND_LONG_DATA, Busy> {
        if let Some(f) = &self.in_flight {
            return Err(Busy {
                in_flight: f.cmd.command,
            });
        }
        cmd.confirmation = 0;
        self.in_flight = Some(InFlight {
            cmd: cmd.clone(),
            sent_at: now,
            deadline: now + self.timeout,
            copies: 1,
            max_copies: copies.unwrap_or(self.max_copies).max(1),
        });
        Ok(cmd)
    }

    /// Retires the command in flight without waiting for its answer (an operator's abort):
    /// returns it, so the caller can say so. A later ACK for it is ignored.
    pub fn supersede(&mut self) -> Option<MavCmd> {
        self.in_flight.take().map(|f| f.cmd.command)
    }

    /// An ACK from PX4: the outcome when it answers the command in flight.
    pub fn on_ack(&mut self, now: Duration, ack: &COMMAND_ACK_DATA) -> Option<Outcome> {
        let f = self
            .in_flight
            .as_mut()
            .filter(|f| f.cmd.command == ack.command)?;
        if ack.result == MavResult::MAV_RESULT_IN_PROGRESS {
            f.deadline = now + self.timeout * 3;
            return None;
        }
        self.in_flight = None;
        Some(Outcome::Answered {
            command: ack.command,
            result: ack.result,
        })
    }

    /// Advances time. `heard_at` is when PX4's last heartbeat arrived (already checked by the
    /// authority rule): a copy past its deadline is resent only if that heartbeat came after
    /// it. Returns a copy to send, or the time-out.
    pub fn poll(
        &mut self,
        now: Duration,
        heard_at: Option<Duration>,
    ) -> (Option<COMMAND_LONG_DATA>, Option<Outcome>) {
        let Some(f) = self.in_flight.as_mut() else {
            return (None, None);
        };
        if now < f.deadline {
            return (None, None);
        }
        let fresh = heard_at.is_some_and(|h| h > f.sent_at);
        if f.copies < f.max_copies && fresh {
            f.copies += 1;
            f.sent_at = now;
            f.deadline = now + self.timeout;
            f.cmd.confirmation = f.cmd.confirmation.wrapping_add(1);
            return (Some(f.cmd.clone()), None);
        }
        // Out of copies, or no heartbeat to vouch for another within a second timeout.
        if f.copies >= f.max_copies || now >= f.deadline + self.timeout {
            let out = Outcome::TimedOut {
                command: f.cmd.command,
                copies: f.copies,
            };
            self.in_flight = None;
            return (None, Some(out));
        }
        (None, None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use laei_link::command::command_long;

    const SET_MODE: MavCmd = MavCmd::MAV_CMD_DO_SET_MODE;
    const LAND: MavCmd = MavCmd::MAV_CMD_NAV_LAND;

    fn ms(t: u64) -> Duration {
        Duration::from_millis(t)
    }

    fn ack(command: MavCmd, result: MavResult) -> COMMAND_ACK_DATA {
        COMMAND_ACK_DATA {
            command,
            result,
            ..Default::default()
        }
    }

    fn slot() -> CommandSlot {
        CommandSlot::new(ms(1000), 3)
    }

    #[test]
    fn a_second_command_is_refused_while_one_is_in_flight() {
        let mut s = slot();
        s.start(ms(0), command_long(1, 1, SET_MODE, [0.0; 7]), None)
            .expect("free");
        assert_eq!(
            s.start(ms(10), command_long(1, 1, LAND, [0.0; 7]), None),
            Err(Busy {
                in_flight: SET_MODE
            })
        );
        assert_eq!(
            s.in_flight(),
            Some(SET_MODE),
            "the first is still in flight"
        );
        assert_eq!(s.supersede(), Some(SET_MODE));
        assert!(
            s.on_ack(ms(20), &ack(SET_MODE, MavResult::MAV_RESULT_ACCEPTED))
                .is_none(),
            "a retired command's answer is ignored"
        );
        assert!(
            s.start(ms(30), command_long(1, 1, LAND, [0.0; 7]), None)
                .is_ok()
        );
    }

    #[test]
    fn a_copy_goes_out_only_after_a_heartbeat_newer_than_the_last() {
        let mut s = slot();
        s.start(ms(600), command_long(1, 1, SET_MODE, [0.0; 7]), None)
            .expect("free");
        // Deadline passed, but the last heartbeat is older than the copy: no resend.
        assert_eq!(s.poll(ms(1600), Some(ms(500))), (None, None));
        assert_eq!(s.poll(ms(1500), None), (None, None));
        // A heartbeat after the copy vouches for the next.
        let (copy, outcome) = s.poll(ms(1600), Some(ms(1200)));
        assert_eq!(copy.expect("copy").confirmation, 1);
        assert!(outcome.is_none());
        // Without a heartbeat for a second timeout the command ends unanswered.
        assert_eq!(s.poll(ms(2700), Some(ms(1200))), (None, None));
        let (copy, outcome) = s.poll(ms(3600), Some(ms(1200)));
        assert!(copy.is_none());
        assert_eq!(
            outcome,
            Some(Outcome::TimedOut {
                command: SET_MODE,
                copies: 2
            })
        );
    }

    #[test]
    fn a_single_copy_command_times_out_after_one_timeout() {
        let mut s = slot();
        s.start(
            ms(0),
            command_long(1, 1, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0; 7]),
            Some(1),
        )
        .expect("free");
        let (copy, outcome) = s.poll(ms(1000), Some(ms(999_999)));
        assert!(copy.is_none(), "ARM is never resent");
        assert_eq!(
            outcome,
            Some(Outcome::TimedOut {
                command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                copies: 1
            })
        );
    }
}
