//! Turning off, on the bridge's own PX4 link, the streams it never reads (`[px4] mute_streams`).
//!
//! PX4's onboard link sends ~470 messages a second; the bridge reads five kinds of them. Each
//! muted stream is asked off with `MAV_CMD_SET_MESSAGE_INTERVAL` (param1 the message id, param2
//! -1), which PX4 applies to the link the command came in on only. Sans-IO: arrivals, ACKs and
//! time are inputs; commands to send and events to log are outputs.
//!
//! * A stream is asked off only once it is seen arriving from the autopilot, so nothing is asked
//!   of a PX4 that does not send it.
//! * One request is in flight at a time: a `COMMAND_ACK` does not say which message it is for.
//! * A request is resent after `[px4] command_timeout_s` without an ACK, by the same
//!   `CommandTracker` as every other PX4 command, and asked again after TEMPORARILY_REJECTED, up
//!   to `command_attempts` times; DENIED, UNSUPPORTED or FAILED keep the stream as it is. Either way the bridge flies on: the streams only cost CPU.
//! * Once accepted, a stream is not asked again while the link stays up, so a program that turns
//!   it back on is not fought. When PX4's heartbeat comes back after a loss (PX4 may have
//!   rebooted with its default streams), every stream starts over.

use laei_link::command::{CommandOutcome, CommandTracker, command_long};
use mavlink::dialects::common::{COMMAND_ACK_DATA, COMMAND_LONG_DATA, MavCmd, MavResult};
use std::time::Duration;

/// What became of a muted stream, for the log.
#[derive(Debug, Clone, PartialEq)]
pub enum StreamEvent {
    /// PX4 accepted turning `name` off.
    Muted { name: &'static str },
    /// PX4 keeps sending `name`: it refused, or never answered.
    Kept { name: &'static str, reason: String },
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum State {
    /// Not asked since the link came up.
    Idle,
    /// The request in flight (in `StreamTrimmer::commands`), last sent at `since`.
    Asked {
        since: Duration,
    },
    /// TEMPORARILY_REJECTED: asked again at `at`.
    Retry {
        at: Duration,
    },
    Muted,
    Kept,
}

#[derive(Debug, Clone)]
struct Stream {
    id: u32,
    name: &'static str,
    seen: bool,
    state: State,
    /// Requests started since the link came up (a resend is not a new one).
    tries: u32,
}

/// The muted streams of one PX4 link.
#[derive(Debug, Clone)]
pub struct StreamTrimmer {
    streams: Vec<Stream>,
    target: (u8, u8),
    timeout: Duration,
    attempts: u32,
    /// Resends and time-outs of the request in flight, as for every other PX4 command.
    commands: CommandTracker,
}

impl StreamTrimmer {
    /// Mutes `names` (MAVLink common message names; unknown ones are skipped, `validate()` has
    /// refused them already) on the link to PX4 `target` = (system, component).
    pub fn new(names: &[String], target: (u8, u8), timeout: Duration, attempts: u32) -> Self {
        let streams = names
            .iter()
            .filter_map(|n| {
                let id = laei_link::px4::message_id(n)?;
                let name = mavlink_name(id)?;
                Some(Stream {
                    id,
                    name,
                    seen: false,
                    state: State::Idle,
                    tries: 0,
                })
            })
            .collect();
        Self {
            streams,
            target,
            timeout,
            attempts: attempts.max(1),
            commands: CommandTracker::new(timeout, attempts),
        }
    }

    /// A message with id `id` arrived from the autopilot.
    pub fn on_message(&mut self, id: u32) {
        if let Some(s) = self.streams.iter_mut().find(|s| s.id == id) {
            s.seen = true;
        }
    }

    fn asked(&mut self) -> Option<&mut Stream> {
        self.streams
            .iter_mut()
            .find(|s| matches!(s.state, State::Asked { .. }))
    }

    /// A `COMMAND_ACK` from the autopilot; `None` unless it answers our request.
    pub fn on_ack(&mut self, now: Duration, ack: &COMMAND_ACK_DATA) -> Option<StreamEvent> {
        if ack.command != MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL {
            return None;
        }
        let Some(CommandOutcome::Acked { result, .. }) = self.commands.on_ack(now, ack) else {
            return None;
        };
        let (timeout, attempts) = (self.timeout, self.attempts);
        let s = self.asked()?;
        let State::Asked { since } = s.state else {
            return None;
        };
        match result {
            MavResult::MAV_RESULT_ACCEPTED => {
                s.state = State::Muted;
                Some(StreamEvent::Muted { name: s.name })
            }
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED if s.tries < attempts => {
                s.state = State::Retry {
                    at: since + timeout,
                };
                None
            }
            other => {
                s.state = State::Kept;
                Some(StreamEvent::Kept {
                    name: s.name,
                    reason: format!("PX4 answered {}", laei_link::px4::result_name(other)),
                })
            }
        }
    }

    /// PX4's heartbeat came back after a loss: it may have rebooted with its default streams.
    pub fn reset(&mut self) {
        self.commands.cancel();
        for s in &mut self.streams {
            s.seen = false;
            s.state = State::Idle;
            s.tries = 0;
        }
    }

    /// Advances time: the request to send now, if any, and what became of a stream.
    pub fn poll(&mut self, now: Duration) -> (Option<COMMAND_LONG_DATA>, Option<StreamEvent>) {
        let mut event = None;
        if self.asked().is_some() {
            let (resend, outcome) = self.commands.poll(now);
            let Some(s) = self.asked() else {
                return (None, None);
            };
            if let Some(cmd) = resend {
                s.state = State::Asked { since: now };
                return (Some(cmd), None);
            }
            let Some(CommandOutcome::TimedOut { attempts, .. }) = outcome else {
                return (None, None);
            };
            s.state = State::Kept;
            event = Some(StreamEvent::Kept {
                name: s.name,
                reason: format!("no COMMAND_ACK after {attempts} attempts"),
            });
        }
        let due = |s: &Stream| match s.state {
            State::Idle => s.seen,
            State::Retry { at } => now >= at,
            _ => false,
        };
        let Some(s) = self.streams.iter_mut().find(|s| due(s)) else {
            return (None, event);
        };
        s.state = State::Asked { since: now };
        s.tries += 1;
        let cmd = command_long(
            self.target.0,
            self.target.1,
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [s.id as f32, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        (Some(self.commands.start(now, cmd)), event)
    }

    /// The names of the streams PX4 accepted turning off.
    pub fn muted(&self) -> Vec<&'static str> {
        self.streams
            .iter()
            .filter(|s| s.state == State::Muted)
            .map(|s| s.name)
            .collect()
    }
}

/// The dialect's own `'static` name of message `id`.
fn mavlink_name(id: u32) -> Option<&'static str> {
    use mavlink::Message;
    mavlink::dialects::common::MavMessage::default_message_from_id(id).map(|m| m.message_name())
}

#[cfg(test)]
mod tests {
    use super::*;

    const ATTITUDE: u32 = 30;
    const GPI: u32 = 33;

    fn trimmer() -> StreamTrimmer {
        let names = ["ATTITUDE", "GLOBAL_POSITION_INT", "HIGHRES_IMU"].map(String::from);
        StreamTrimmer::new(&names, (1, 1), Duration::from_secs(1), 3)
    }

    fn ack(result: MavResult) -> COMMAND_ACK_DATA {
        COMMAND_ACK_DATA {
            command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            result,
            ..Default::default()
        }
    }

    fn ms(n: u64) -> Duration {
        Duration::from_millis(n)
    }

    #[test]
    fn only_streams_seen_arriving_are_asked_off_one_at_a_time() {
        let mut t = trimmer();
        assert_eq!(t.poll(ms(0)), (None, None), "nothing seen, nothing asked");
        t.on_message(GPI);
        t.on_message(ATTITUDE);
        t.on_message(0); // a heartbeat is never muted
        let (cmd, _) = t.poll(ms(10));
        let cmd = cmd.expect("a request");
        assert_eq!(cmd.command, MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL);
        assert_eq!((cmd.target_system, cmd.target_component), (1, 1));
        assert_eq!((cmd.param1, cmd.param2), (ATTITUDE as f32, -1.0));
        assert_eq!(t.poll(ms(20)), (None, None), "one in flight");
        assert_eq!(
            t.on_ack(ms(25), &ack(MavResult::MAV_RESULT_ACCEPTED)),
            Some(StreamEvent::Muted { name: "ATTITUDE" })
        );
        let (cmd, _) = t.poll(ms(30));
        assert_eq!(cmd.map(|c| c.param1), Some(GPI as f32));
        t.on_ack(ms(35), &ack(MavResult::MAV_RESULT_ACCEPTED));
        assert_eq!(t.poll(ms(40)), (None, None), "HIGHRES_IMU never arrived");
        assert_eq!(t.muted(), ["ATTITUDE", "GLOBAL_POSITION_INT"]);
    }

    #[test]
    fn an_unanswered_request_is_resent_then_given_up() {
        let mut t = trimmer();
        t.on_message(ATTITUDE);
        assert!(t.poll(ms(0)).0.is_some());
        assert_eq!(t.poll(ms(999)), (None, None));
        let (again, _) = t.poll(ms(1000));
        assert_eq!(again.map(|c| c.confirmation), Some(1));
        let (third, _) = t.poll(ms(2000));
        assert_eq!(third.map(|c| c.confirmation), Some(2));
        let (none, ev) = t.poll(ms(3000));
        assert!(none.is_none());
        assert!(matches!(
            ev,
            Some(StreamEvent::Kept {
                name: "ATTITUDE",
                ..
            })
        ));
        assert!(t.muted().is_empty());
        assert_eq!(t.poll(ms(9000)), (None, None), "not asked again");
    }

    #[test]
    fn a_refusal_keeps_the_stream_and_a_temporary_one_is_retried() {
        let mut t = trimmer();
        t.on_message(ATTITUDE);
        t.on_message(GPI);
        t.poll(ms(0));
        assert_eq!(
            t.on_ack(ms(5), &ack(MavResult::MAV_RESULT_TEMPORARILY_REJECTED)),
            None
        );
        assert_eq!(t.poll(ms(1000)).0.map(|c| c.param1), Some(ATTITUDE as f32));
        let ev = t.on_ack(ms(1005), &ack(MavResult::MAV_RESULT_DENIED));
        assert_eq!(
            ev,
            Some(StreamEvent::Kept {
                name: "ATTITUDE",
                reason: "PX4 answered DENIED".into()
            })
        );
        assert_eq!(t.poll(ms(1010)).0.map(|c| c.param1), Some(GPI as f32));
    }

    #[test]
    fn other_acks_are_not_ours_and_a_reconnection_starts_over() {
        let mut t = trimmer();
        t.on_message(ATTITUDE);
        t.poll(ms(0));
        let arm = COMMAND_ACK_DATA {
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            result: MavResult::MAV_RESULT_ACCEPTED,
            ..Default::default()
        };
        assert_eq!(t.on_ack(ms(1), &arm), None);
        t.on_ack(ms(2), &ack(MavResult::MAV_RESULT_ACCEPTED));
        t.on_message(ATTITUDE); // still in flight from PX4, or another program turned it on
        assert_eq!(
            t.poll(ms(3)),
            (None, None),
            "an accepted stream is not fought"
        );
        t.reset();
        assert_eq!(
            t.poll(ms(4)),
            (None, None),
            "not seen since the reconnection"
        );
        t.on_message(ATTITUDE);
        assert!(t.poll(ms(5)).0.is_some());
    }

    #[test]
    fn unknown_names_are_skipped() {
        let names = ["NOT_A_MESSAGE", "ATTITUDE"].map(String::from);
        let mut t = StreamTrimmer::new(&names, (1, 1), Duration::from_secs(1), 1);
        t.on_message(ATTITUDE);
        assert!(t.poll(ms(0)).0.is_some());
    }
}
