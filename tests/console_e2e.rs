//! Issue 20, end to end: the operator's console through a whole demo mission with a UAV marked
//! failed and reinstated, a command the UAV refuses, and the primary mothership killed (the
//! backup takes over) and restarted with `--resume`. Every answer is checked.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn laei() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_laei"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

/// `laei fleet ARGS --admin A --admin B`: (exit code, stdout, stderr).
fn fleet(admins: &[String], args: &[&str]) -> (i32, String, String) {
    let mut c = laei();
    c.arg("fleet");
    for a in admins {
        c.args(["--admin", a]);
    }
    let out = c.args(args).output().expect("laei fleet");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn status(admins: &[String]) -> Option<serde_json::Value> {
    let (code, out, _) = fleet(admins, &["--json", "status"]);
    (code == 0)
        .then(|| serde_json::from_str(&out).ok())
        .flatten()
}

fn wait_for(what: &str, within: Duration, mut f: impl FnMut() -> bool) {
    let t = Instant::now();
    while !f() {
        assert!(t.elapsed() < within, "{what}: not within {within:?}");
        std::thread::sleep(Duration::from_millis(250));
    }
}

mod common;
use common::Kill;

#[test]
fn the_console_reports_every_uavs_answer_through_a_reinstatement_and_a_failover() {
    let demo = Demo::start();
    let admins = &demo.admins;
    every_uav_flies_under_the_primary(admins);
    let mut watch = Watch::start(admins);
    fail_and_reinstate_uav_2(admins);
    a_goal_and_params_are_answered_by_the_uavs(admins);
    hold_start_land_and_a_refused_rtl(admins);
    the_backup_leads_after_the_primary_is_killed(admins);
    watch.saw_both_leaders();
    demo.wait_for_the_primary_to_resume();
}

/// The running demo (killed when dropped, before its output directory is removed).
struct Demo {
    /// Held only to be killed on drop.
    _proc: Kill,
    dir: tempfile::TempDir,
    admins: Vec<String>,
}

impl Demo {
    /// Starts the demo (primary killed at 22 s, restarted 6 s later) and waits until it is ready.
    fn start() -> Self {
        let dir = tempfile::tempdir().expect("tmp");
        let mut demo = Kill(
            laei()
                .args(["demo", "--out"])
                .arg(dir.path())
                .args([
                    "--gcs-base",
                    "0",
                    "--gcs-remote",
                    "none",
                    "--timeout",
                    "120",
                ])
                .args(["--kill-mothership", "--kill-mothership-at", "22"])
                .args(["--restart-mothership-after", "6"])
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .expect("demo"),
        );
        let rx = common::stderr_lines(&mut demo.0);
        // The demo names both supervisors' admin APIs in its readiness file.
        let log = std::sync::Mutex::new(Vec::<String>::new());
        let ready = common::demo_ready(dir.path(), &mut demo.0, Duration::from_secs(60), || {
            while let Ok(l) = rx.try_recv() {
                log.lock().unwrap_or_else(|e| e.into_inner()).push(l);
            }
            log.lock().unwrap_or_else(|e| e.into_inner()).join("\n")
        });
        let admins: Vec<String> = ready["admins"]
            .as_array()
            .map(|a| {
                a.iter()
                    .filter_map(|s| s.as_str().map(String::from))
                    .collect()
            })
            .unwrap_or_default();
        assert_eq!(admins.len(), 2, "{admins:?}");
        Self {
            _proc: demo,
            dir,
            admins,
        }
    }

    /// The restarted primary carried on from its journal (`--resume`) and stepped down.
    fn wait_for_the_primary_to_resume(&self) {
        wait_for("the primary restarted", Duration::from_secs(30), || {
            std::fs::read_to_string(self.dir.path().join("mothership-primary-2.log"))
                .is_ok_and(|l| l.contains("resuming from"))
        });
    }
}

/// Flying: the primary leads with term 1, every UAV in its mission.
fn every_uav_flies_under_the_primary(admins: &[String]) {
    wait_for("every UAV in mission", Duration::from_secs(60), || {
        status(admins).is_some_and(|s| {
            s["uavs"]
                .as_array()
                .is_some_and(|u| u.len() == 5 && u.iter().all(|u| u["phase"] == "mission"))
        })
    });
    let (code, table, err) = fleet(admins, &["status"]);
    assert_eq!(code, 0, "{err}");
    assert!(table.contains("LEADS, term 1"), "{table}");
    assert!(table.contains("standby, term 1, following 250"), "{table}");
    assert!(table.contains("OFFBOARD"), "PX4's mode is shown: {table}");
}

/// A `laei fleet watch` that runs through the failover, its output read as it goes.
struct Watch {
    proc: Kill,
    seen: std::sync::Arc<std::sync::Mutex<String>>,
}

impl Watch {
    /// Starts the watch (read as it goes: a full pipe would stall it).
    fn start(admins: &[String]) -> Self {
        let mut watch = Kill(
            laei()
                .arg("fleet")
                .args(["--admin", &admins[0], "--admin", &admins[1]])
                .args(["watch", "--every", "0.5", "--count", "0"])
                .stdout(Stdio::piped())
                .stderr(Stdio::null())
                .spawn()
                .expect("watch"),
        );
        let seen = std::sync::Arc::new(std::sync::Mutex::new(String::new()));
        {
            let out = watch.0.stdout.take().expect("watch stdout");
            let seen = seen.clone();
            std::thread::spawn(move || {
                for line in BufReader::new(out).lines().map_while(Result::ok) {
                    if let Ok(mut s) = seen.lock() {
                        s.push_str(&line);
                        s.push('\n');
                    }
                }
            });
        }
        Self { proc: watch, seen }
    }

    /// The watch saw both leaders, and the outage did not end it.
    fn saw_both_leaders(&mut self) {
        wait_for(
            "the watch shows the new leader",
            Duration::from_secs(10),
            || self.seen.lock().is_ok_and(|s| s.contains("LEADS, term 2")),
        );
        assert!(
            self.proc.0.try_wait().expect("watch").is_none(),
            "the watch exited"
        );
        let seen = self.seen.lock().map(|s| s.clone()).unwrap_or_default();
        assert!(seen.contains("LEADS, term 1"), "{seen}");
        assert!(seen.contains("does not answer"), "{seen}");
    }
}

/// Marked failed by the operator, heard healthy, offered, reinstated: UAV 2 flies a goal of its
/// own again.
fn fail_and_reinstate_uav_2(admins: &[String]) {
    let (code, out, err) = fleet(admins, &["fail", "2"]);
    assert_eq!(code, 0, "{out}{err}");
    wait_for(
        "UAV 2 offered for reinstatement",
        Duration::from_secs(10),
        || status(admins).is_some_and(|s| s["reinstatable"] == serde_json::json!([2])),
    );
    let (_, table, _) = fleet(admins, &["status"]);
    assert!(table.contains("laei fleet reinstate 2"), "{table}");
    let (code, out, err) = fleet(admins, &["reinstate", "2"]);
    assert_eq!(code, 0, "{out}{err}");
    // Every UAV's own answer to the new assignment, UAV 2's included.
    assert!(out.contains("UAV 2: accepted (term 1, epoch"), "{out}");
    assert_eq!(out.matches("accepted").count(), 5, "{out}");
    let s = status(admins).expect("status");
    assert_eq!(s["failed"], serde_json::json!([]), "{s}");
    // Not failed any more: the mothership says so, exit 1.
    let (code, _, err) = fleet(admins, &["reinstate", "2"]);
    assert_eq!(code, 1);
    assert!(err.contains("not failed"), "{err}");
}

/// A goal and η: the UAVs' own answers; another UAV's goal is refused by the mothership.
fn a_goal_and_params_are_answered_by_the_uavs(admins: &[String]) {
    let s = status(admins).expect("status");
    let goal_of = |id: u64| {
        s["uavs"]
            .as_array()
            .and_then(|u| u.iter().find(|u| u["id"] == id))
            .map(|u| u["goal"].clone())
            .expect("goal")
    };
    let (g1, g2) = (goal_of(1), goal_of(2));
    let (x, y) = (g1[0].to_string(), g1[1].to_string());
    let (code, out, err) = fleet(admins, &["assign", "1", &x, &y]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("UAV 1: accepted"), "{out}");
    // Another UAV's goal: refused by the mothership (the mission would deadlock).
    let (x2, y2) = (g2[0].to_string(), g2[1].to_string());
    let (code, _, err) = fleet(admins, &["assign", "1", &x2, &y2]);
    assert_eq!(code, 1);
    assert!(err.contains("UAV 2's goal"), "{err}");
    let (code, out, err) = fleet(admins, &["params", "--v-max", "0.3"]);
    assert_eq!(code, 0, "{out}{err}");
    assert_eq!(out.matches("accepted").count(), 5, "{out}");
}

/// HOLD and START accepted by all five, LAND by UAV 5, and an RTL the UAV itself refuses.
fn hold_start_land_and_a_refused_rtl(admins: &[String]) {
    // Every UAV's own answer: HOLD accepted by all five, START too.
    let (code, out, err) = fleet(admins, &["hold"]);
    assert_eq!(code, 0, "{out}{err}");
    assert_eq!(out.matches("accepted").count(), 5, "{out}");
    let (code, out, _) = fleet(admins, &["start"]);
    assert_eq!(code, 0, "{out}");
    // LAND accepted by UAV 5; an RTL while it lands is refused by the UAV itself, and the
    // console says so with exit 1 (it used to print "ok").
    let (code, out, _) = fleet(admins, &["land", "5"]);
    assert_eq!(code, 0, "{out}");
    assert!(out.contains("UAV 5: accepted"), "{out}");
    let (code, out, err) = fleet(admins, &["rtl", "5"]);
    assert_eq!(code, 1, "{out}{err}");
    assert!(
        out.contains("UAV 5: refused by the UAV: unsupported"),
        "{out}"
    );
    assert!(err.contains("0 of 1 UAVs accepted"), "{err}");
}

/// The primary is killed at 22 s: the backup leads with term 2, and the console follows.
fn the_backup_leads_after_the_primary_is_killed(admins: &[String]) {
    wait_for("the backup leads", Duration::from_secs(40), || {
        status(admins).is_some_and(|s| s["supervisor_id"] == 251 && s["term"] == 2)
    });
    let (code, table, err) = fleet(admins, &["status"]);
    assert_eq!(code, 0, "{err}");
    assert!(table.contains("LEADS, term 2"), "{table}");
    assert!(
        table.contains("does not answer"),
        "the dead primary: {table}"
    );
    // Commands go to the new leader.
    let (code, out, err) = fleet(admins, &["hold", "1"]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("UAV 1: accepted"), "{out}");
    let (code, out, _) = fleet(admins, &["start", "1"]);
    assert_eq!(code, 0, "{out}");
}
