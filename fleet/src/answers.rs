//! Each UAV's own answer to a console request: the supervisor's status polled for the UAV's
//! LAEI_ACK (a mission command's sequence number, or an assignment's or η's term and epoch).

use crate::{Client, FleetError};
use laei_mothership::status::{CommandAck, UavStatus};
use std::time::Duration;

/// Which guidance a UAV's answer is awaited for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Guidance {
    Goal,
    Eta,
}

/// The UAVs a request for `uav` (all with `None`) addresses.
pub async fn addressed(c: &Client, uav: Option<u8>) -> Result<Vec<u8>, FleetError> {
    if let Some(id) = uav {
        return Ok(vec![id]);
    }
    let status = c.status().await?;
    Ok(status.uavs.iter().map(|u| u.id).collect())
}

/// The UAVs flying guidance: not failed, holding a goal.
pub async fn guided_uavs(c: &Client) -> Result<Vec<u8>, FleetError> {
    let status = c.status().await?;
    Ok(status
        .uavs
        .iter()
        .filter(|u| !u.failed && u.goal.is_some())
        .map(|u| u.id)
        .collect())
}

/// Answers, UAV id → the JSON line printed for it.
pub type Answers = std::collections::BTreeMap<u64, serde_json::Value>;

/// Polls the supervisor's status until `answer_of(uav, what it waits for)` gives each waiting
/// UAV's answer, or `wait` seconds pass; the UAVs still waiting then get `timed_out`.
pub async fn poll_answers<T: Copy>(
    c: &Client,
    mut waiting: std::collections::BTreeMap<u64, T>,
    wait: f64,
    answer_of: impl Fn(&UavStatus, T) -> Option<serde_json::Value>,
    timed_out: serde_json::Value,
) -> Result<Answers, FleetError> {
    let mut report = Answers::new();
    let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(wait.max(0.1));
    while !waiting.is_empty() && tokio::time::Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(150)).await;
        for u in &c.status().await?.uavs {
            let id = u64::from(u.id);
            if let Some(answer) = waiting.get(&id).and_then(|t| answer_of(u, *t)) {
                waiting.remove(&id);
                report.insert(id, answer);
            }
        }
    }
    for id in waiting.keys() {
        report.insert(*id, timed_out.clone());
    }
    Ok(report)
}

/// The command sequence number each addressed UAV's LAEI_ACK will carry (the admin API's `seq`).
pub fn seq_of(answer: &serde_json::Value) -> std::collections::BTreeMap<u64, u64> {
    answer["seq"]
        .as_object()
        .map(|m| {
            m.iter()
                .filter_map(|(id, seq)| Some((id.parse().ok()?, seq.as_u64()?)))
                .collect()
        })
        .unwrap_or_default()
}

/// A UAV's LAEI_ACK to the mission command of `term` (if the answer names one) and `seq`.
pub fn command_ack_of(u: &UavStatus, term: Option<u64>, seq: u64) -> Option<&CommandAck> {
    u.command_ack
        .as_ref()
        .filter(|a| u64::from(a.seq) == seq && term.is_none_or(|t| u64::from(a.term) == t))
}

/// Each UAV's own LAEI_ACK for the guidance of the answer's (term, epoch), or none in time. A
/// failed UAV is not sent guidance: it is reported as such, not waited for.
pub async fn guidance_answers(
    c: &Client,
    answer: &serde_json::Value,
    ids: &[u8],
    what: Guidance,
) -> Result<Answers, FleetError> {
    use serde_json::json;
    let (Some(term), Some(epoch)) = (answer["term"].as_u64(), answer["epoch"].as_u64()) else {
        return Err(FleetError::NoTerm(answer.to_string()));
    };
    let waiting = ids.iter().map(|i| (u64::from(*i), ())).collect();
    let answer_of = |u: &UavStatus, ()| {
        if u.failed {
            return Some(
                json!({ "accepted": true, "answer": "failed: not sent guidance", "result": null }),
            );
        }
        let ack = match what {
            Guidance::Goal => u.assignment_ack.as_ref(),
            Guidance::Eta => u.eta_ack.as_ref(),
        };
        // Its answer to this (term, epoch) or a later one (a later epoch supersedes it).
        let ack = ack.filter(|a| (u64::from(a.term), u64::from(a.seq)) >= (term, epoch))?;
        let accepted = ack.result == "accepted";
        let answer = if accepted {
            format!("accepted (term {}, epoch {})", ack.term, ack.seq)
        } else {
            format!("refused by the UAV: {}", ack.result)
        };
        Some(json!({ "accepted": accepted, "answer": answer, "result": ack.result }))
    };
    let timed_out = json!({ "accepted": false, "answer": format!("no answer within {COMMAND_WAIT_S} s"), "result": null });
    poll_answers(c, waiting, COMMAND_WAIT_S, answer_of, timed_out).await
}

/// Seconds the console waits for each UAV's own answer to a command.
pub const COMMAND_WAIT_S: f64 = 3.0;

/// Each addressed UAV's own answer to a START/HOLD/LAND/RTL: its LAEI_ACK for the command's
/// (term, sequence), read from the supervisor's status, or none within `wait` seconds.
pub async fn command_answers(
    c: &Client,
    answer: &serde_json::Value,
    wait: f64,
) -> Result<Answers, FleetError> {
    use serde_json::json;
    let term = answer["term"].as_u64();
    let answer_of = |u: &UavStatus, seq| {
        let ack = command_ack_of(u, term, seq)?;
        let accepted = ack.result == "accepted";
        let answer = if accepted {
            format!("accepted ({})", u.phase)
        } else {
            format!(
                "refused by the UAV: {} (not possible in phase {}{})",
                ack.result,
                u.phase,
                u.px4_mode
                    .as_ref()
                    .map(|m| format!(", PX4 {m}"))
                    .unwrap_or_default()
            )
        };
        Some(json!({ "accepted": accepted, "answer": answer, "result": ack.result }))
    };
    let timed_out = json!({ "accepted": false, "answer": format!("no answer within {wait} s"), "result": null });
    poll_answers(c, seq_of(answer), wait, answer_of, timed_out).await
}

/// Phases a UAV is in only after it accepted a launch.
pub const LAUNCHED: [&str; 5] = [
    "priming",
    "arming",
    "entering_offboard",
    "climbing",
    "mission",
];

/// Each addressed UAV's own answer to a launch: held back by the mothership (and why), its
/// LAEI_ACK (accepted, or refused with its no-go checks), or none within `wait` seconds.
pub async fn launch_answers(
    c: &Client,
    answer: &serde_json::Value,
    wait: f64,
) -> Result<Answers, FleetError> {
    use serde_json::json;
    let term = answer["term"].as_u64();
    let answer_of = |u: &UavStatus, seq| {
        let Some(ack) = command_ack_of(u, term, seq) else {
            // Every answer lost: the UAV's own state still says whether it launched.
            return LAUNCHED.contains(&u.phase.as_str()).then(|| {
                json!({ "launched": true, "answer": format!("launched ({}; its answer was lost)", u.phase) })
            });
        };
        let launched = ack.result == "accepted";
        let detail = if launched {
            "launched: priming, then ARM once PX4's pre-arm checks pass".to_string()
        } else {
            format!(
                "refused by the UAV: {} ({})",
                ack.result,
                crate::launch::no_go_checks(u).join(", ")
            )
        };
        Some(json!({ "launched": launched, "answer": detail }))
    };
    let timed_out = json!({ "launched": false, "answer": format!("no answer within {wait} s") });
    let mut report = poll_answers(c, seq_of(answer), wait, answer_of, timed_out).await?;
    if let Some(held) = answer["held"].as_object() {
        for (id, why) in held {
            let id: u64 = id.parse().unwrap_or(0);
            report.insert(
                id,
                json!({ "launched": false, "answer": format!("not sent: {}", why.as_str().unwrap_or("?")) }),
            );
        }
    }
    Ok(report)
}
