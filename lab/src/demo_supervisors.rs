//! The demo's motherships: a primary and a backup `laei mothership` process on the relay, the
//! `--kill-mothership` fault (SIGKILL of the primary) and its optional restart from its journal.

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use tokio::process::{Child, Command};

/// What a `laei mothership` child prints once bound.
#[derive(Debug, Clone, Deserialize)]
pub struct MothershipReady {
    pub admin: Option<String>,
}

#[derive(Debug)]
pub struct Supervisors {
    exe: PathBuf,
    fleet: PathBuf,
    out: PathBuf,
    relay: String,
    pub primary: Option<Child>,
    pub backup: Option<Child>,
    pub primary_ready: Option<MothershipReady>,
    pub backup_ready: Option<MothershipReady>,
    pub killed_at: Option<f64>,
    pub killed_at_unix: Option<f64>,
    pub restarted_at: Option<f64>,
    restarts: u32,
}

/// The motherships' part of `summary.json`.
#[derive(Debug, Clone, Default, Serialize)]
pub struct SupervisionSummary {
    pub primary: Option<serde_json::Value>,
    pub backup: Option<serde_json::Value>,
    /// Every primary run before the last (killed ones leave no summary; restarted ones do).
    pub primary_killed_at_s: Option<f64>,
    /// The same instant as Unix time (for the journal audit).
    pub primary_killed_at_unix: Option<f64>,
    pub primary_restarted_at_s: Option<f64>,
    pub detections: u64,
    pub recoveries: u64,
    pub takeovers: u64,
    pub step_downs: u64,
    /// Coverage before → after of each recovery.
    pub coverage: Vec<[f64; 2]>,
    /// One line per supervisor event, for the table.
    pub events: Vec<String>,
}

impl Supervisors {
    pub async fn start(exe: &Path, fleet: &Path, out: &Path, relay: &str) -> Result<Self> {
        for role in ["primary", "backup"] {
            let _ = std::fs::remove_file(out.join(format!("{role}.journal.json")));
            let _ = std::fs::remove_file(out.join(format!("mothership-{role}.events.jsonl")));
        }
        let mut s = Self {
            exe: exe.to_path_buf(),
            fleet: fleet.to_path_buf(),
            out: out.to_path_buf(),
            relay: relay.to_string(),
            primary: None,
            backup: None,
            primary_ready: None,
            backup_ready: None,
            killed_at: None,
            killed_at_unix: None,
            restarted_at: None,
            restarts: 0,
        };
        let (c, r) = s.spawn("primary").await?;
        s.primary = Some(c);
        s.primary_ready = Some(r);
        let (c, r) = s.spawn("backup").await?;
        s.backup = Some(c);
        s.backup_ready = Some(r);
        Ok(s)
    }

    async fn spawn(&mut self, role: &str) -> Result<(Child, MothershipReady)> {
        let log = if role == "primary" && self.restarts > 0 {
            self.out
                .join(format!("mothership-primary-{}.log", self.restarts + 1))
        } else {
            self.out.join(format!("mothership-{role}.log"))
        };
        let mut cmd = Command::new(&self.exe);
        cmd.arg("mothership")
            .arg("--fleet")
            .arg(&self.fleet)
            .args([
                "--role",
                role,
                "--bind",
                "127.0.0.1:0",
                "--admin",
                "127.0.0.1:0",
            ])
            .args(["--endpoint", &self.relay])
            .arg("--journal")
            .arg(self.out.join(format!("{role}.journal.json")))
            // A restarted primary carries on from the journal its kill left; a first start is
            // fresh (the journal of an earlier demo in the same directory was removed).
            .arg(if role == "primary" && self.restarts > 0 {
                "--resume"
            } else {
                "--fresh"
            })
            .arg("--summary")
            .arg(self.out.join(format!("mothership-{role}.json")))
            .arg("--events")
            .arg(self.out.join(format!("mothership-{role}.events.jsonl")))
            .stdout(std::process::Stdio::piped());
        let mut child = crate::launch::spawn_logged(&mut cmd, &log)?;
        let ready: MothershipReady = crate::launch::read_ready(&mut child, Duration::from_secs(20))
            .await
            .with_context(|| {
                format!(
                    "the {role} mothership did not get ready (see {})",
                    log.display()
                )
            })?;
        Ok((child, ready))
    }

    /// SIGKILL of the primary: no summary, no clean shutdown; its journal stays.
    pub async fn kill_primary(&mut self, t: f64) {
        if let Some(mut c) = self.primary.take() {
            let _ = c.start_kill();
            let _ = c.wait().await;
            self.killed_at = Some(t);
            self.killed_at_unix = Some(
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map(|d| d.as_secs_f64())
                    .unwrap_or(0.0),
            );
            // The journal exactly as the kill left it (a restart overwrites it), for the audit.
            let _ = std::fs::copy(
                self.out.join("primary.journal.json"),
                self.out.join("primary.journal.at-kill.json"),
            );
            let _ = std::fs::remove_file(self.out.join("mothership-primary.json"));
        }
    }

    /// Starts the primary again on its journal (it resumes, hears the backup's higher term and
    /// steps down).
    pub async fn restart_primary(&mut self, t: f64) -> Result<()> {
        self.restarts += 1;
        let (c, r) = self.spawn("primary").await?;
        self.primary = Some(c);
        self.primary_ready = Some(r);
        self.restarted_at = Some(t);
        Ok(())
    }

    /// The admin address of whichever supervisor is running (primary first).
    pub fn admin(&self) -> Option<String> {
        self.primary
            .as_ref()
            .and(self.primary_ready.as_ref())
            .or(self.backup_ready.as_ref())
            .and_then(|r| r.admin.clone())
    }

    /// Both supervisors' admin addresses.
    pub fn admins(&self) -> Vec<String> {
        [self.primary_ready.as_ref(), self.backup_ready.as_ref()]
            .into_iter()
            .flatten()
            .filter_map(|r| r.admin.clone())
            .collect()
    }

    /// SIGTERM to both, so they write their summaries; then the summary.
    pub async fn stop(&mut self, demo_start_unix: f64) -> SupervisionSummary {
        for c in [self.primary.as_mut(), self.backup.as_mut()]
            .into_iter()
            .flatten()
        {
            if let Some(pid) = c.id() {
                let _ = std::process::Command::new("kill")
                    .args(["-TERM", &pid.to_string()])
                    .status();
            }
        }
        let deadline = Instant::now() + Duration::from_secs(5);
        for c in [self.primary.as_mut(), self.backup.as_mut()]
            .into_iter()
            .flatten()
        {
            let left = deadline.saturating_duration_since(Instant::now());
            if tokio::time::timeout(left, c.wait()).await.is_err() {
                let _ = c.start_kill();
            }
        }
        let read = |role: &str| -> Option<serde_json::Value> {
            let p = self.out.join(format!("mothership-{role}.json"));
            std::fs::read(&p)
                .ok()
                .and_then(|b| serde_json::from_slice(&b).ok())
        };
        let mut s = SupervisionSummary {
            primary: read("primary"),
            backup: read("backup"),
            primary_killed_at_s: self.killed_at,
            primary_killed_at_unix: self.killed_at_unix,
            primary_restarted_at_s: self.restarted_at,
            ..Default::default()
        };
        // The events come from each supervisor's events file, written as they happened: a
        // SIGKILLed primary leaves no summary, but its detections and recoveries count.
        let events_of = |role: &str| -> Vec<serde_json::Value> {
            std::fs::read_to_string(self.out.join(format!("mothership-{role}.events.jsonl")))
                .unwrap_or_default()
                .lines()
                .filter_map(|l| serde_json::from_str(l).ok())
                .collect()
        };
        for role in ["primary", "backup"] {
            let evs = events_of(role);
            let count = |kind: &str| evs.iter().filter(|e| e["event"] == kind).count() as u64;
            s.detections += count("uav_failed");
            s.recoveries += count("recovery");
            s.takeovers += count("took_over");
            s.step_downs += count("stepped_down");
            for e in &evs {
                let t = e["unix_s"].as_f64().map_or(0.0, |u| u - demo_start_unix);
                let line = match e["event"].as_str().unwrap_or("") {
                    "uav_failed" => format!(
                        "{role} at {t:.1} s: UAV {} failed ({})",
                        e["id"],
                        e["reason"].as_str().unwrap_or("")
                    ),
                    "recovery" => {
                        let b = e["coverage_before"].as_f64().unwrap_or(0.0);
                        let a = e["coverage_after"].as_f64().unwrap_or(0.0);
                        s.coverage.push([b, a]);
                        format!(
                            "{role} at {t:.1} s: recovery with UAVs {}, coverage {:.1} % -> {:.1} %",
                            e["operational"],
                            100.0 * b,
                            100.0 * a
                        )
                    }
                    "took_over" => format!("{role} at {t:.1} s: took over with term {}", e["term"]),
                    "stepped_down" => format!(
                        "{role} at {t:.1} s: stepped down (supervisor {} has term {})",
                        e["by"], e["term"]
                    ),
                    "reassigned" => format!(
                        "{role} at {t:.1} s: pairwise exchange, {} swap(s), distance {:.3} -> {:.3}",
                        e["swaps"],
                        e["cost_before"].as_f64().unwrap_or(0.0),
                        e["cost_after"].as_f64().unwrap_or(0.0)
                    ),
                    _ => continue,
                };
                s.events.push(line);
            }
        }
        s
    }
}
