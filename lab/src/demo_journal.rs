//! The `--kill-mothership` audit: nothing a UAV acknowledged may be lost by a SIGKILL of the
//! primary. A tap on the relay records, from the wire, every assignment, acknowledgement and
//! supervisor heartbeat with its arrival time; at the kill the primary's journal is copied as the
//! kill left it; afterwards the journal and the backup's takeover state are checked against what
//! was acknowledged before the kill.

use laei_proto::dialect as ld;
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::SystemTime;

/// One acknowledged assignment seen on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Acked {
    pub at: f64,
    pub uav: u8,
    pub term: u32,
    pub epoch: u32,
    pub goal: [f64; 2],
}

/// What the tap saw (times in Unix seconds).
#[derive(Debug, Default)]
pub struct WireLog {
    /// (target, term, epoch) → goal, from `LAEI_GOAL_ASSIGNMENT`.
    assignments: BTreeMap<(u8, u32, u32), [f64; 2]>,
    /// Accepted `LAEI_ACK`s of assignments.
    acks: Vec<(f64, u8, u32, u32)>,
    /// Active supervisors' heartbeats: (time, sysid, term, epoch, failed ids).
    heartbeats: Vec<(f64, u8, u32, u32, Vec<u8>)>,
    pub frames: u64,
}

pub type SharedWireLog = Arc<Mutex<WireLog>>;

fn unix(t: SystemTime) -> f64 {
    t.duration_since(SystemTime::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

/// Decodes every datagram the relay received into `log` (signed links with the fleet's key).
pub async fn tap(
    mut rx: tokio::sync::mpsc::UnboundedReceiver<(SystemTime, Vec<u8>)>,
    key: Option<laei_proto::SigningKey>,
    log: SharedWireLog,
) {
    let mut codec = laei_proto::Codec::new(0, 0, key);
    while let Some((t, bytes)) = rx.recv().await {
        let at = unix(t);
        let frames = codec.decode(&bytes, laei_proto::signing_timestamp_now());
        let Ok(mut w) = log.lock() else { return };
        for f in frames.into_iter().flatten() {
            w.frames += 1;
            let from = u8::try_from(f.header.system_id).unwrap_or(0);
            match &f.msg {
                ld::MavMessage::LAEI_GOAL_ASSIGNMENT(a) => {
                    w.assignments.insert(
                        (a.target_uav, a.term, a.epoch),
                        [f64::from(a.goal_x), f64::from(a.goal_y)],
                    );
                }
                ld::MavMessage::LAEI_ACK(a)
                    if a.acked_msgid == laei_proto::ids::GOAL_ASSIGNMENT
                        && a.result == ld::LaeiAckResult::LAEI_ACK_RESULT_ACCEPTED =>
                {
                    w.acks.push((at, a.uav_id, a.term, a.epoch));
                }
                ld::MavMessage::LAEI_SUPERVISOR_HEARTBEAT(h)
                    if h.state == ld::LaeiSupervisorState::LAEI_SUPERVISOR_STATE_ACTIVE =>
                {
                    let failed = laei_proto::bits(&h.failed);
                    w.heartbeats.push((at, from, h.term, h.epoch, failed));
                }
                _ => {}
            }
        }
    }
}

/// The audit's verdict (`summary.json`'s `journal_audit`).
#[derive(Debug, Clone, Serialize)]
pub struct Audit {
    pub killed_at_unix: f64,
    /// Highest epoch of the killed primary's term acknowledged by a UAV before the kill.
    pub acked_epoch: u32,
    /// Each UAV's last acknowledged assignment (of the primary's term) before the kill.
    pub acked: Vec<Acked>,
    /// Failed marks the primary announced in its heartbeats before the kill.
    pub announced_failed: Vec<u8>,
    pub journal_term: Option<u32>,
    pub journal_epoch: Option<u32>,
    pub journal_failed: Vec<u8>,
    pub backup_took_over: bool,
    pub backup_epoch: Option<u32>,
    pub backup_failed: Vec<u8>,
    /// Everything acknowledged or announced that the journal or the backup does not hold.
    pub losses: Vec<String>,
    pub ok: bool,
}

fn close(a: [f64; 2], b: [f64; 2]) -> bool {
    (a[0] - b[0]).abs() < 1e-3 && (a[1] - b[1]).abs() < 1e-3
}

/// A JSON list of UAV ids.
fn ids(v: &serde_json::Value) -> BTreeSet<u8> {
    v.as_array()
        .map(|a| {
            a.iter()
                .filter_map(|v| v.as_u64())
                .map(|v| v as u8)
                .collect()
        })
        .unwrap_or_default()
}

fn u32_of(v: &serde_json::Value) -> Option<u32> {
    v.as_u64().map(|v| v as u32)
}

fn goal_of(v: &serde_json::Value) -> Option<[f64; 2]> {
    let p = v["pos"].as_array()?;
    Some([p.first()?.as_f64()?, p.get(1)?.as_f64()?])
}

/// Checks the journal left by the kill (`journal_at_kill`) and the backup's takeover (from its
/// summary's `took_over` event) against what the wire log says was acknowledged before the kill.
pub fn audit(
    log: &WireLog,
    primary_sysid: u8,
    killed_at_unix: f64,
    journal_at_kill: &Path,
    backup_summary: Option<&serde_json::Value>,
) -> Audit {
    let mut losses = Vec::new();
    // The primary's term: the highest term its heartbeats carried before the kill.
    let term = log
        .heartbeats
        .iter()
        .filter(|h| h.1 == primary_sysid && h.0 < killed_at_unix)
        .map(|h| h.2)
        .max()
        .unwrap_or(1);
    let mut last: BTreeMap<u8, Acked> = BTreeMap::new();
    for &(at, uav, t, epoch) in log
        .acks
        .iter()
        .filter(|a| a.0 < killed_at_unix && a.2 == term)
    {
        let Some(goal) = log.assignments.get(&(uav, t, epoch)).copied() else {
            continue;
        };
        let a = Acked {
            at,
            uav,
            term: t,
            epoch,
            goal,
        };
        if last.get(&uav).is_none_or(|p| p.epoch <= epoch) {
            last.insert(uav, a);
        }
    }
    let acked_epoch = last.values().map(|a| a.epoch).max().unwrap_or(0);
    let announced: BTreeSet<u8> = log
        .heartbeats
        .iter()
        .filter(|h| h.1 == primary_sysid && h.0 < killed_at_unix && h.2 == term)
        .flat_map(|h| h.4.iter().copied())
        .collect();

    let journal: Option<serde_json::Value> = std::fs::read(journal_at_kill)
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok());
    let (mut j_term, mut j_epoch, mut j_failed) = (None, None, BTreeSet::new());
    match &journal {
        None => losses.push(format!(
            "no readable journal at {}",
            journal_at_kill.display()
        )),
        Some(j) => {
            j_term = u32_of(&j["term"]);
            j_epoch = u32_of(&j["epoch"]);
            j_failed = ids(&j["failed"]);
            if j_term != Some(term) {
                losses.push(format!(
                    "journal term {j_term:?}, the primary's term was {term}"
                ));
            }
            if j_epoch.unwrap_or(0) < acked_epoch {
                losses.push(format!(
                    "journal epoch {j_epoch:?} is behind the acknowledged epoch {acked_epoch}"
                ));
            }
            for a in last.values() {
                let g = goal_of(&j["goals"][a.uav.to_string()]);
                // The journal may hold a newer epoch's goal; at the acknowledged epoch it must
                // hold the acknowledged goal.
                if j_epoch == Some(a.epoch) && !g.is_some_and(|g| close(g, a.goal)) {
                    losses.push(format!(
                        "journal goal of UAV {} is {g:?}, acknowledged {:?} at epoch {}",
                        a.uav, a.goal, a.epoch
                    ));
                }
            }
            for id in announced.difference(&j_failed) {
                losses.push(format!("journal lost the failed mark of UAV {id}"));
            }
        }
    }

    let took_over = backup_summary.and_then(|b| {
        b["events"]
            .as_array()?
            .iter()
            .find(|e| e["event"] == "took_over")
            .cloned()
    });
    let mut b_epoch = None;
    let mut b_failed = BTreeSet::new();
    match &took_over {
        None => losses.push("the backup never took over".into()),
        Some(e) => {
            b_epoch = u32_of(&e["epoch"]);
            b_failed = ids(&e["failed"]);
            if b_epoch.unwrap_or(0) < acked_epoch {
                losses.push(format!(
                    "the backup took over at epoch {b_epoch:?}, behind the acknowledged {acked_epoch}"
                ));
            }
            for id in announced.difference(&b_failed) {
                losses.push(format!("the backup lost the failed mark of UAV {id}"));
            }
            for a in last.values() {
                let g = goal_of(&e["goals"][a.uav.to_string()]);
                let j = journal
                    .as_ref()
                    .and_then(|j| goal_of(&j["goals"][a.uav.to_string()]));
                // The acknowledged goal, or a newer one the primary had already journaled.
                let newer = j.filter(|_| j_epoch.is_some_and(|e| e > a.epoch));
                let kept =
                    g.is_some_and(|g| close(g, a.goal) || newer.is_some_and(|j| close(g, j)));
                if !kept && !b_failed.contains(&a.uav) {
                    losses.push(format!(
                        "the backup took over UAV {} with goal {g:?}, acknowledged {:?} (epoch {})",
                        a.uav, a.goal, a.epoch
                    ));
                }
            }
        }
    }
    Audit {
        killed_at_unix,
        acked_epoch,
        acked: last.into_values().collect(),
        announced_failed: announced.into_iter().collect(),
        journal_term: j_term,
        journal_epoch: j_epoch,
        journal_failed: j_failed.into_iter().collect(),
        backup_took_over: took_over.is_some(),
        backup_epoch: b_epoch,
        backup_failed: b_failed.into_iter().collect(),
        ok: losses.is_empty(),
        losses,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn log() -> WireLog {
        let mut w = WireLog::default();
        w.assignments.insert((1, 1, 1), [0.5, 0.5]);
        w.assignments.insert((1, 1, 2), [0.7, 0.1]);
        w.acks.push((10.0, 1, 1, 1));
        w.acks.push((12.0, 1, 1, 2));
        w.heartbeats.push((11.0, 251, 1, 2, vec![3]));
        w
    }

    fn files(journal: serde_json::Value) -> (tempfile::TempDir, std::path::PathBuf) {
        let d = tempfile::tempdir().expect("tmp");
        let p = d.path().join("j.json");
        std::fs::write(&p, journal.to_string()).expect("write");
        (d, p)
    }

    fn backup(epoch: u32, failed: &[u8], goal: [f64; 2]) -> serde_json::Value {
        serde_json::json!({"events": [{"event": "took_over", "term": 2, "epoch": epoch,
            "failed": failed, "goals": {"1": {"id": 0, "pos": goal}}}]})
    }

    #[test]
    fn a_journal_and_backup_holding_everything_acknowledged_pass() {
        let (_d, p) = files(serde_json::json!({"term": 1, "epoch": 2, "failed": [3],
            "goals": {"1": {"id": 0, "pos": [0.7, 0.1]}}}));
        let a = audit(&log(), 251, 13.0, &p, Some(&backup(2, &[3], [0.7, 0.1])));
        assert!(a.ok, "{:?}", a.losses);
        assert_eq!(a.acked_epoch, 2);
        assert_eq!(a.announced_failed, vec![3]);
    }

    #[test]
    fn a_lagging_journal_a_lost_mark_and_a_wrong_goal_are_each_named() {
        let (_d, p) = files(serde_json::json!({"term": 1, "epoch": 1, "failed": [],
            "goals": {"1": {"id": 0, "pos": [0.5, 0.5]}}}));
        let a = audit(&log(), 251, 13.0, &p, Some(&backup(1, &[], [0.5, 0.5])));
        assert!(!a.ok);
        let all = a.losses.join("\n");
        assert!(all.contains("journal epoch Some(1) is behind"), "{all}");
        assert!(
            all.contains("journal lost the failed mark of UAV 3"),
            "{all}"
        );
        assert!(
            all.contains("the backup lost the failed mark of UAV 3"),
            "{all}"
        );
        assert!(
            all.contains("the backup took over at epoch Some(1)"),
            "{all}"
        );
        assert!(
            all.contains("the backup took over UAV 1 with goal"),
            "{all}"
        );
    }

    #[test]
    fn what_came_after_the_kill_is_not_held_against_it() {
        let (_d, p) = files(serde_json::json!({"term": 1, "epoch": 1, "failed": [],
            "goals": {"1": {"id": 0, "pos": [0.5, 0.5]}}}));
        // Killed at 10.5 s: only the epoch-1 ack came before; the heartbeat with UAV 3 after.
        let a = audit(&log(), 251, 10.5, &p, Some(&backup(1, &[], [0.5, 0.5])));
        assert!(a.ok, "{:?}", a.losses);
        assert_eq!(a.acked_epoch, 1);
    }

    #[test]
    fn a_missing_journal_or_takeover_is_a_loss() {
        let a = audit(&log(), 251, 13.0, Path::new("/nonexistent/j.json"), None);
        assert!(!a.ok);
        assert_eq!(a.losses.len(), 2, "{:?}", a.losses);
    }
}
