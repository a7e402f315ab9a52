//! What PX4's commander and mavlink receiver do with incoming messages: commands and their ACKs,
//! offboard setpoints, TIMESYNC requests.

use super::{Link, Setpoint, Vehicle, failsafe};
use laei_link::px4::{Px4Mode, auto_sub, main_mode};
use mavlink::MavHeader;
use mavlink::dialects::common::*;
use std::time::Duration;

/// `param2` of ARM_DISARM that forces a disarm in the air.
const FORCE_DISARM: f32 = 21196.0;

type Out = Vec<MavMessage>;

impl Vehicle {
    /// Handles one message from `header` on the onboard link; returns the replies (COMMAND_ACK,
    /// STATUSTEXT, a requested message, a TIMESYNC answer), in order.
    #[must_use = "the vehicle's answers go back to whoever sent to it: deliver every one"]
    pub fn handle(
        &mut self,
        now: Duration,
        header: MavHeader,
        msg: &MavMessage,
    ) -> Vec<MavMessage> {
        self.handle_on(now, Link::Onboard, header, msg)
    }

    /// Handles one message that came in on `link`; the replies go back on that link. Both
    /// links command the same vehicle. A STATUSTEXT a request causes is PX4's mavlink log, sent
    /// on every link with a GCS: the other links get it with their next streams.
    #[must_use = "the vehicle's answers go back to whoever sent to it: deliver every one"]
    pub fn handle_on(
        &mut self,
        now: Duration,
        link: Link,
        header: MavHeader,
        msg: &MavMessage,
    ) -> Vec<MavMessage> {
        self.observe(now, link, msg);
        self.asking = link;
        let mut out = self.reply(now, header, msg);
        self.asking = Link::Onboard;
        let texts: Vec<MavMessage> = out
            .iter()
            .filter(|m| matches!(m, MavMessage::STATUSTEXT(_)))
            .cloned()
            .collect();
        if !texts.is_empty() {
            for other in Link::ALL.into_iter().filter(|&l| l != link) {
                self.links[other.index()].queue(&texts);
            }
        }
        self.gate_statustext(now, link, &mut out);
        out
    }

    #[allow(deprecated)] // MISSION_REQUEST and MISSION_ITEM: older GCSs still send them.
    fn reply(&mut self, now: Duration, header: MavHeader, msg: &MavMessage) -> Out {
        match msg {
            MavMessage::COMMAND_LONG(c) => {
                if !self.is_for_me(c.target_system, c.target_component) {
                    return Vec::new();
                }
                let p = [
                    c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7,
                ];
                self.command(now, header, c.command, p)
            }
            MavMessage::COMMAND_INT(c) => {
                if !self.is_for_me(c.target_system, c.target_component) {
                    return Vec::new();
                }
                let p = [
                    c.param1, c.param2, c.param3, c.param4, c.x as f32, c.y as f32, c.z,
                ];
                self.command(now, header, c.command, p)
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(s) => {
                if s.target_system == self.sysid || s.target_system == 0 {
                    self.setpoint(now, s);
                }
                Vec::new()
            }
            MavMessage::TIMESYNC(t) if t.tc1 == 0 => vec![MavMessage::TIMESYNC(TIMESYNC_DATA {
                tc1: now.as_nanos() as i64,
                ts1: t.ts1,
                target_system: header.system_id as u8,
                target_component: header.component_id,
            })],
            MavMessage::PARAM_REQUEST_LIST(_)
            | MavMessage::PARAM_REQUEST_READ(_)
            | MavMessage::PARAM_SET(_) => self.param_message(header, msg),
            MavMessage::MISSION_REQUEST_LIST(_)
            | MavMessage::MISSION_CLEAR_ALL(_)
            | MavMessage::MISSION_COUNT(_)
            | MavMessage::MISSION_REQUEST_INT(_)
            | MavMessage::MISSION_REQUEST(_)
            | MavMessage::MISSION_ITEM_INT(_)
            | MavMessage::MISSION_ITEM(_)
            | MavMessage::MISSION_REQUEST_PARTIAL_LIST(_)
            | MavMessage::MISSION_WRITE_PARTIAL_LIST(_) => self.mission_message(header, msg),
            _ => Vec::new(),
        }
    }

    pub(crate) fn is_for_me(&self, system: u8, component: u8) -> bool {
        (system == self.sysid || system == 0) && (component == self.compid || component == 0)
    }

    fn command(&mut self, now: Duration, header: MavHeader, cmd: MavCmd, p: [f32; 7]) -> Out {
        use MavCmd::*;
        use MavResult::*;
        let mut extra = Vec::new();
        let ack = |result: MavResult| {
            MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                command: cmd,
                result,
                progress: 0,
                result_param2: 0,
                target_system: header.system_id as u8,
                target_component: header.component_id,
            })
        };
        let result = match cmd {
            MAV_CMD_COMPONENT_ARM_DISARM => self.cmd_arm(now, p, &mut extra),
            MAV_CMD_DO_SET_MODE => {
                let r = self.cmd_set_mode(now, p);
                if r == MAV_RESULT_TEMPORARILY_REJECTED
                    && failsafe::is_manual(Px4Mode {
                        main: p[1] as u8,
                        sub: 0,
                    })
                {
                    // A manual mode without manual control: PX4 acks ACCEPTED, then (2 ms
                    // later) TEMPORARILY_REJECTED and says why; the mode stays.
                    let name = failsafe::manual_mode_name(p[1] as u8);
                    let mut out = vec![ack(MAV_RESULT_ACCEPTED), ack(r)];
                    out.extend(self.statustext(
                        MavSeverity::MAV_SEVERITY_CRITICAL,
                        &format!("Switching to {name} is currently not available"),
                    ));
                    return out;
                }
                if r == MAV_RESULT_ACCEPTED {
                    // PX4 acknowledges every accepted DO_SET_MODE twice.
                    let mut out = vec![ack(r)];
                    out.extend(extra);
                    out.push(ack(r));
                    return out;
                }
                r
            }
            MAV_CMD_NAV_TAKEOFF => {
                let home_amsl = self.p.origin_alt_m - self.home.down;
                self.takeoff_alt = if p[6].is_finite() && f64::from(p[6]) - home_amsl > 0.5 {
                    f64::from(p[6]) - home_amsl
                } else {
                    self.p.takeoff_alt_m
                };
                self.user_mode(Px4Mode::TAKEOFF);
                MAV_RESULT_ACCEPTED
            }
            MAV_CMD_NAV_LAND => {
                self.user_mode(Px4Mode::LAND);
                extra.extend(self.statustext(
                    MavSeverity::MAV_SEVERITY_INFO,
                    "Landing at current position",
                ));
                MAV_RESULT_ACCEPTED
            }
            MAV_CMD_NAV_RETURN_TO_LAUNCH => {
                self.user_mode(Px4Mode::RTL);
                // The RTL text right behind the ACK on the asking link (the others get it with
                // their streams).
                extra.append(&mut self.links[self.asking.index()].outbox);
                MAV_RESULT_ACCEPTED
            }
            MAV_CMD_SET_MESSAGE_INTERVAL => {
                let known = p[0].is_finite()
                    && p[0] >= 0.0
                    && p[1].is_finite()
                    && self.set_stream_interval(p[0] as u32, f64::from(p[1]), now);
                if known {
                    MAV_RESULT_ACCEPTED
                } else {
                    MAV_RESULT_DENIED
                }
            }
            MAV_CMD_REQUEST_MESSAGE => {
                match (p[0].is_finite() && p[0] >= 0.0)
                    .then(|| self.message(p[0] as u32, now))
                    .flatten()
                {
                    Some(m) => {
                        extra.push(m);
                        MAV_RESULT_ACCEPTED
                    }
                    None => MAV_RESULT_DENIED,
                }
            }
            // Superseded by REQUEST_MESSAGE(148), still sent by MAVSDK and QGroundControl.
            #[allow(deprecated)]
            MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => {
                if p[0] >= 0.5 {
                    extra.extend(self.message(super::stream_ids::AUTOPILOT_VERSION, now));
                }
                MAV_RESULT_ACCEPTED
            }
            _ => MAV_RESULT_UNSUPPORTED,
        };
        let mut out = vec![ack(result)];
        out.extend(extra);
        out
    }

    /// A mode change the user asked for: it ends any failsafe.
    fn user_mode(&mut self, mode: Px4Mode) {
        self.failsafe = None;
        if !Self::prevents_arming(mode) {
            self.mode_after_disarm = mode;
        }
        self.set_mode(mode);
    }

    fn cmd_arm(&mut self, now: Duration, p: [f32; 7], out: &mut Out) -> MavResult {
        use MavResult::*;
        if p[0] >= 0.5 {
            if self.armed {
                return MAV_RESULT_ACCEPTED;
            }
            if self.landed != MavLandedState::MAV_LANDED_STATE_ON_GROUND {
                return MAV_RESULT_TEMPORARILY_REJECTED;
            }
            if !self.can_arm_in(self.mode, now) {
                out.extend(self.statustext(
                    MavSeverity::MAV_SEVERITY_CRITICAL,
                    "Arming denied: Resolve system health failures first",
                ));
                return MAV_RESULT_TEMPORARILY_REJECTED;
            }
            self.arm(now);
            out.extend(
                self.statustext(MavSeverity::MAV_SEVERITY_INFO, "Armed by external command"),
            );
            MAV_RESULT_ACCEPTED
        } else {
            if !self.armed {
                return MAV_RESULT_ACCEPTED;
            }
            if self.landed == MavLandedState::MAV_LANDED_STATE_ON_GROUND || p[1] == FORCE_DISARM {
                self.disarm();
                out.extend(self.statustext(
                    MavSeverity::MAV_SEVERITY_INFO,
                    "Disarmed by external command",
                ));
                return MAV_RESULT_ACCEPTED;
            }
            out.extend(self.statustext(
                MavSeverity::MAV_SEVERITY_CRITICAL,
                "Disarming denied: not landed",
            ));
            MAV_RESULT_TEMPORARILY_REJECTED
        }
    }

    fn cmd_set_mode(&mut self, now: Duration, p: [f32; 7]) -> MavResult {
        use MavResult::*;
        let valid = |v: f32| v.is_finite() && (0.0..=255.0).contains(&v);
        if !(valid(p[0]) && valid(p[1]) && valid(p[2])) {
            return MAV_RESULT_DENIED;
        }
        let custom = (p[0] as u8) & MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() != 0;
        if !custom {
            return MAV_RESULT_DENIED;
        }
        let (main, sub) = (p[1] as u8, p[2] as u8);
        let mode = match main {
            main_mode::OFFBOARD => {
                if self.armed && !self.offboard_signal_present(now) {
                    return MAV_RESULT_TEMPORARILY_REJECTED;
                }
                Px4Mode::OFFBOARD
            }
            main_mode::AUTO => match sub {
                auto_sub::LOITER | auto_sub::TAKEOFF | auto_sub::LAND | auto_sub::RTL => {
                    Px4Mode { main, sub }
                }
                // No mission uploaded; READY is not a mode one switches to.
                auto_sub::MISSION | auto_sub::READY => return MAV_RESULT_TEMPORARILY_REJECTED,
                _ => return MAV_RESULT_DENIED,
            },
            // Manual modes need manual control input (RC, or a GCS's MANUAL_CONTROL). Position
            // mode is flown; the others are flown as Position too.
            m if failsafe::is_manual(Px4Mode { main: m, sub: 0 }) => {
                if !self.manual_control_present(now) {
                    return MAV_RESULT_TEMPORARILY_REJECTED;
                }
                Px4Mode { main, sub: 0 }
            }
            _ => return MAV_RESULT_DENIED,
        };
        self.user_mode(mode);
        MAV_RESULT_ACCEPTED
    }

    /// SET_POSITION_TARGET_LOCAL_NED: LOCAL_NED or BODY_NED, something not ignored, finite.
    #[allow(deprecated)] // MAV_FRAME_BODY_NED (8) is what PX4 accepts.
    fn setpoint(&mut self, now: Duration, s: &SET_POSITION_TARGET_LOCAL_NED_DATA) {
        let frame_ok = matches!(
            s.coordinate_frame,
            MavFrame::MAV_FRAME_LOCAL_NED | MavFrame::MAV_FRAME_BODY_NED
        );
        let m = s.type_mask.bits();
        let used = |bit: u16| m & (1 << bit) == 0;
        let pick = |base: u16, v: [f32; 3]| {
            let mut out = [None; 3];
            for (i, o) in out.iter_mut().enumerate() {
                if used(base + i as u16) {
                    *o = Some(f64::from(v[i]));
                }
            }
            out
        };
        // Yaw is not modelled (the vehicle keeps heading 0), so BODY_NED equals LOCAL_NED here.
        let sp = Setpoint {
            pos: pick(0, [s.x, s.y, s.z]),
            vel: pick(3, [s.vx, s.vy, s.vz]),
            acc: pick(6, [s.afx, s.afy, s.afz]),
        };
        let all = sp.pos.iter().chain(&sp.vel).chain(&sp.acc);
        let any = all.clone().any(Option::is_some);
        let finite = all.flatten().all(|v| v.is_finite());
        if !(frame_ok && any && finite) {
            self.sp_rejected += 1;
            return;
        }
        self.sp_accepted += 1;
        self.sp = Some(sp);
        self.sp_queue.push_back((now, sp));
        if self.sp_queue.len() > 256 {
            self.sp_queue.pop_front();
        }
        if self
            .sp_last
            .is_none_or(|t| now.saturating_sub(t).as_secs_f64() > self.max_gap())
        {
            self.sp_stream_start = Some(now);
        }
        self.sp_last = Some(now);
    }
}
