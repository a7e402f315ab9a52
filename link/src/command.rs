//! Sending MAVLink commands reliably, sans-IO: one command in flight, resent with an incremented
//! `confirmation` until PX4 acknowledges it or the attempts run out. Duplicate and stray
//! `COMMAND_ACK`s (PX4 SITL acknowledged OFFBOARD twice) are recognised and ignored.

use mavlink::dialects::common::{COMMAND_ACK_DATA, COMMAND_LONG_DATA, MavCmd, MavResult};
use std::time::Duration;

/// The outcome of a command.
#[derive(Debug, Clone, PartialEq)]
pub enum CommandOutcome {
    /// PX4 answered; `result` may be a rejection.
    Acked {
        command: MavCmd,
        result: MavResult,
        attempts: u32,
    },
    /// No answer after every attempt.
    TimedOut { command: MavCmd, attempts: u32 },
}

#[derive(Debug, Clone)]
struct Pending {
    cmd: COMMAND_LONG_DATA,
    deadline: Duration,
    attempts: u32,
    max_attempts: u32,
}

#[derive(Debug, Clone)]
pub struct CommandTracker {
    pending: Option<Pending>,
    timeout: Duration,
    max_attempts: u32,
    duplicate_acks: u64,
}

impl CommandTracker {
    pub fn new(timeout: Duration, max_attempts: u32) -> Self {
        Self {
            pending: None,
            timeout,
            max_attempts: max_attempts.max(1),
            duplicate_acks: 0,
        }
    }

    /// The command in flight, if any.
    pub fn pending(&self) -> Option<MavCmd> {
        self.pending.as_ref().map(|p| p.cmd.command)
    }

    /// ACKs that matched no command in flight.
    pub fn duplicate_acks(&self) -> u64 {
        self.duplicate_acks
    }

    /// Starts `cmd` (replacing any command in flight) and returns the message to send.
    pub fn start(&mut self, now: Duration, cmd: COMMAND_LONG_DATA) -> COMMAND_LONG_DATA {
        self.start_limited(now, cmd, self.max_attempts)
    }

    /// [`start`](Self::start), sending `cmd` at most `max_attempts` times in all (1: never
    /// resent; the time-out outcome comes after one `timeout`). For commands whose every copy
    /// counts, such as ARM: a resent ARM is another ARM.
    pub fn start_limited(
        &mut self,
        now: Duration,
        mut cmd: COMMAND_LONG_DATA,
        max_attempts: u32,
    ) -> COMMAND_LONG_DATA {
        cmd.confirmation = 0;
        self.pending = Some(Pending {
            cmd: cmd.clone(),
            deadline: now + self.timeout,
            attempts: 1,
            max_attempts: max_attempts.max(1),
        });
        cmd
    }

    /// Handles an ACK from the target system. Returns the outcome when it answers the command in
    /// flight; `None` for a duplicate or stray ACK.
    pub fn on_ack(&mut self, now: Duration, ack: &COMMAND_ACK_DATA) -> Option<CommandOutcome> {
        let Some(p) = self
            .pending
            .as_mut()
            .filter(|p| p.cmd.command == ack.command)
        else {
            self.duplicate_acks += 1;
            return None;
        };
        if ack.result == MavResult::MAV_RESULT_IN_PROGRESS {
            p.deadline = now + self.timeout * 3;
            return None;
        }
        let attempts = p.attempts;
        self.pending = None;
        Some(CommandOutcome::Acked {
            command: ack.command,
            result: ack.result,
            attempts,
        })
    }

    /// Advances time: returns a retransmission to send, or the time-out outcome.
    pub fn poll(&mut self, now: Duration) -> (Option<COMMAND_LONG_DATA>, Option<CommandOutcome>) {
        let Some(p) = self.pending.as_mut() else {
            return (None, None);
        };
        if now < p.deadline {
            return (None, None);
        }
        if p.attempts >= p.max_attempts {
            let out = CommandOutcome::TimedOut {
                command: p.cmd.command,
                attempts: p.attempts,
            };
            self.pending = None;
            return (None, Some(out));
        }
        p.attempts += 1;
        p.deadline = now + self.timeout;
        p.cmd.confirmation = p.cmd.confirmation.wrapping_add(1);
        (Some(p.cmd.clone()), None)
    }

    /// Forgets the command in flight (the link went away).
    pub fn cancel(&mut self) {
        self.pending = None;
    }
}

/// A `COMMAND_LONG` for `target`/`comp` with its seven parameters.
pub fn command_long(target: u8, comp: u8, command: MavCmd, params: [f32; 7]) -> COMMAND_LONG_DATA {
    COMMAND_LONG_DATA {
        param1: params[0],
        param2: params[1],
        param3: params[2],
        param4: params[3],
        param5: params[4],
        param6: params[5],
        param7: params[6],
        command,
        target_system: target,
        target_component: comp,
        confirmation: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ack(command: MavCmd, result: MavResult) -> COMMAND_ACK_DATA {
        COMMAND_ACK_DATA {
            command,
            result,
            ..Default::default()
        }
    }

    const ARM: MavCmd = MavCmd::MAV_CMD_COMPONENT_ARM_DISARM;
    const SET_MODE: MavCmd = MavCmd::MAV_CMD_DO_SET_MODE;

    #[test]
    fn retries_with_confirmation_then_times_out() {
        let mut t = CommandTracker::new(Duration::from_millis(500), 3);
        let sent = t.start(
            Duration::ZERO,
            command_long(1, 1, ARM, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        );
        assert_eq!(sent.confirmation, 0);
        assert_eq!(t.poll(Duration::from_millis(499)), (None, None));
        let (resend, _) = t.poll(Duration::from_millis(500));
        assert_eq!(resend.expect("resend").confirmation, 1);
        let (resend, _) = t.poll(Duration::from_millis(1000));
        assert_eq!(resend.expect("resend").confirmation, 2);
        let (resend, out) = t.poll(Duration::from_millis(1500));
        assert!(resend.is_none());
        assert_eq!(
            out,
            Some(CommandOutcome::TimedOut {
                command: ARM,
                attempts: 3
            })
        );
        assert_eq!(t.pending(), None);
    }

    #[test]
    fn duplicate_acks_are_ignored_and_counted() {
        let mut t = CommandTracker::new(Duration::from_millis(500), 3);
        t.start(
            Duration::ZERO,
            command_long(1, 1, SET_MODE, [1.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        );
        let first = t.on_ack(
            Duration::from_millis(10),
            &ack(SET_MODE, MavResult::MAV_RESULT_ACCEPTED),
        );
        assert_eq!(
            first,
            Some(CommandOutcome::Acked {
                command: SET_MODE,
                result: MavResult::MAV_RESULT_ACCEPTED,
                attempts: 1
            })
        );
        // PX4 SITL sent the OFFBOARD ACK twice.
        assert_eq!(
            t.on_ack(
                Duration::from_millis(12),
                &ack(SET_MODE, MavResult::MAV_RESULT_ACCEPTED)
            ),
            None
        );
        // An ACK for another command while ARM is in flight does not complete ARM.
        t.start(
            Duration::from_millis(20),
            command_long(1, 1, ARM, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        );
        assert_eq!(
            t.on_ack(
                Duration::from_millis(21),
                &ack(SET_MODE, MavResult::MAV_RESULT_ACCEPTED)
            ),
            None
        );
        assert_eq!(t.pending(), Some(ARM));
        assert_eq!(t.duplicate_acks(), 2);
    }

    #[test]
    fn rejection_is_an_outcome_and_in_progress_extends_the_deadline() {
        let mut t = CommandTracker::new(Duration::from_millis(500), 2);
        t.start(
            Duration::ZERO,
            command_long(1, 1, ARM, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        );
        assert_eq!(
            t.on_ack(
                Duration::from_millis(100),
                &ack(ARM, MavResult::MAV_RESULT_IN_PROGRESS)
            ),
            None
        );
        assert_eq!(t.poll(Duration::from_millis(900)), (None, None));
        let out = t.on_ack(
            Duration::from_millis(950),
            &ack(ARM, MavResult::MAV_RESULT_TEMPORARILY_REJECTED),
        );
        assert_eq!(
            out,
            Some(CommandOutcome::Acked {
                command: ARM,
                result: MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
                attempts: 1
            })
        );
    }
}
