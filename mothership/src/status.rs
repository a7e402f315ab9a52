//! What `laei fleet status` shows: the supervisor's view of every UAV, as JSON.

use crate::supervisor::{Goal, Role, Supervisor, SupervisorStats};
use laei_proto::dialect::{LaeiCheck, LaeiPhase, LaeiUavFlags, LaeiYieldReason};
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// One UAV's row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UavStatus {
    pub id: u8,
    pub phase: String,
    pub armed: bool,
    pub offboard: bool,
    /// `guided`, `fallback`, `failed`, `holding` or `unknown`.
    pub mode: String,
    pub position: Option<[f64; 2]>,
    /// Velocity (VMAS units per second), from its last state.
    #[serde(default)]
    pub velocity: Option<[f64; 2]>,
    pub goal: Option<[f64; 2]>,
    pub goal_id: Option<u8>,
    pub distance: Option<f64>,
    /// Seconds since its last state.
    pub link_age_s: Option<f64>,
    pub battery_pct: Option<i8>,
    pub link_quality_pct: Option<u8>,
    pub at_goal: bool,
    pub failed: bool,
    /// (term, epoch) it acknowledged.
    pub acked: Option<(u32, u32)>,
    /// (term, epoch) its state says it flies.
    pub flying: Option<(u32, u32)>,
    /// Ready on the ground and every launch check passes.
    pub go: bool,
    /// The launch checklist: check name → `go`, `no-go` (absent: does not apply).
    pub checks: std::collections::BTreeMap<String, String>,
    /// PX4's flight mode as the bridge last heard it (`AUTO.LOITER`, `OFFBOARD`, …).
    pub px4_mode: Option<String>,
    /// Why the bridge yielded, when it has.
    pub yield_reason: Option<String>,
    /// The UAV's answer to the last mission command: term, sequence and result.
    pub command_ack: Option<CommandAck>,
    /// Its answer to the last goal assignment it answered (`seq` is the epoch).
    #[serde(default)]
    pub assignment_ack: Option<CommandAck>,
    /// Its answer to the last η update it answered (`seq` is the epoch).
    #[serde(default)]
    pub eta_ack: Option<CommandAck>,
    /// The last STATUSTEXT the UAV sent (why a launch was refused or abandoned) and its age (s).
    pub last_text: Option<(String, f64)>,
}

/// A UAV's answer to a mission command.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CommandAck {
    pub term: u32,
    pub seq: u32,
    /// `accepted`, `no_go`, `unsupported`, …
    pub result: String,
}

/// The names of the checks in `c` (`px4_prearm, neighbors`).
pub fn check_names(c: LaeiCheck) -> String {
    checks_of(c).join(", ")
}

fn checks_of(c: LaeiCheck) -> Vec<String> {
    c.iter_names()
        .map(|(n, _)| n.trim_start_matches("LAEI_CHECK_").to_ascii_lowercase())
        .collect()
}

fn enum_name(debug: String, prefix: &str) -> String {
    debug.trim_start_matches(prefix).to_ascii_lowercase()
}

fn ack_of((term, seq, result): (u32, u32, laei_proto::dialect::LaeiAckResult)) -> CommandAck {
    CommandAck {
        term,
        seq,
        result: enum_name(format!("{result:?}"), "LAEI_ACK_RESULT_"),
    }
}

/// The whole fleet.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FleetStatus {
    pub supervisor_id: u8,
    pub role: Role,
    pub active: bool,
    pub term: u32,
    pub epoch: u32,
    pub failed: Vec<u8>,
    /// Failed UAVs that report healthy again: `laei fleet reinstate UAV` returns them.
    #[serde(default)]
    pub reinstatable: Vec<u8>,
    pub recoveries: u32,
    pub uavs: Vec<UavStatus>,
    pub stats: SupervisorStats,
    /// The active supervisor this one follows, when in standby.
    pub following: Option<u8>,
    /// Whether the swarm link is signed (the key itself is never shown).
    pub signed: bool,
    pub key_fingerprint: Option<String>,
    /// Frames refused on the swarm link by reason.
    pub refused: std::collections::BTreeMap<String, u64>,
}

fn phase_name(p: LaeiPhase) -> String {
    format!("{p:?}")
        .trim_start_matches("LAEI_PHASE_")
        .to_ascii_lowercase()
}

impl FleetStatus {
    pub fn of(s: &Supervisor, now: Duration) -> Self {
        let uavs = s
            .uavs()
            .map(|r| {
                let st = r.state.as_ref();
                let goal: Option<Goal> = s.goals().get(&r.id).copied();
                let failed = s.failed().contains(&r.id);
                let pos = st.map(|x| [f64::from(x.x), f64::from(x.y)]);
                let has = |f: LaeiUavFlags| st.is_some_and(|x| x.flags.contains(f));
                let mode = if failed {
                    "failed"
                } else if st.is_none() {
                    "unknown"
                } else if has(LaeiUavFlags::LAEI_UAV_FLAGS_HOLDING) {
                    "holding"
                } else if has(LaeiUavFlags::LAEI_UAV_FLAGS_FALLBACK) {
                    "fallback"
                } else {
                    "guided"
                };
                UavStatus {
                    id: r.id,
                    phase: st
                        .map(|x| phase_name(x.phase))
                        .unwrap_or_else(|| "unknown".into()),
                    armed: has(LaeiUavFlags::LAEI_UAV_FLAGS_ARMED),
                    offboard: has(LaeiUavFlags::LAEI_UAV_FLAGS_OFFBOARD),
                    mode: mode.into(),
                    position: pos,
                    velocity: st.map(|x| [f64::from(x.vx), f64::from(x.vy)]),
                    goal: goal.map(|g| g.pos),
                    goal_id: goal.map(|g| g.id),
                    distance: match (pos, goal) {
                        (Some(p), Some(g)) => {
                            Some(((p[0] - g.pos[0]).powi(2) + (p[1] - g.pos[1]).powi(2)).sqrt())
                        }
                        _ => None,
                    },
                    link_age_s: r.last_heard.map(|t| now.saturating_sub(t).as_secs_f64()),
                    battery_pct: st.map(|x| x.battery_remaining).filter(|b| *b >= 0),
                    link_quality_pct: st.map(|x| x.link_quality),
                    at_goal: has(LaeiUavFlags::LAEI_UAV_FLAGS_GOAL_REACHED),
                    failed,
                    acked: s.acked().get(&r.id).copied(),
                    flying: st.map(|x| (x.term, x.epoch)),
                    go: has(LaeiUavFlags::LAEI_UAV_FLAGS_GO),
                    checks: st
                        .map(|x| {
                            let mut m = std::collections::BTreeMap::new();
                            for n in checks_of(x.checks_passed) {
                                m.insert(n, "go".to_string());
                            }
                            for n in checks_of(x.checks_failed) {
                                m.insert(n, "no-go".to_string());
                            }
                            m
                        })
                        .unwrap_or_default(),
                    px4_mode: st.filter(|x| x.px4_custom_mode != 0).map(|x| {
                        laei_link::px4::Px4Mode::from_custom_mode(x.px4_custom_mode).name()
                    }),
                    yield_reason: st
                        .filter(|x| x.yield_reason != LaeiYieldReason::LAEI_YIELD_REASON_NONE)
                        .map(|x| enum_name(format!("{:?}", x.yield_reason), "LAEI_YIELD_REASON_")),
                    command_ack: r.command_ack.map(ack_of),
                    assignment_ack: r.assignment_ack.map(ack_of),
                    eta_ack: r.eta_ack.map(ack_of),
                    last_text: r
                        .last_text
                        .as_ref()
                        .map(|(at, t)| (t.clone(), now.saturating_sub(*at).as_secs_f64())),
                }
            })
            .collect();
        FleetStatus {
            supervisor_id: s.sysid(),
            role: s.role(),
            active: s.active(),
            term: s.term(),
            epoch: s.epoch(),
            failed: s.failed().iter().copied().collect(),
            reinstatable: s.reinstatable(now),
            recoveries: s.recoveries(),
            uavs,
            stats: s.stats(),
            following: if s.active() {
                None
            } else {
                s.peer().map(|p| p.2)
            },
            signed: false,
            key_fingerprint: None,
            refused: Default::default(),
        }
    }
}
