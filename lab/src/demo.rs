//! `laei demo`: the whole mission on loopback. One `laei mock-px4` process flies the world, one
//! `laei bridge` process flies each UAV, a relay passes swarm state between the bridges; the demo
//! watches the mock's ground truth, then writes the table, the picture, the tlogs and
//! `summary.json`.

use anyhow::{Context, Result, bail};
use laei_config::{ControllerKind, Fleet};
use laei_mock_px4::WorldReport;
use serde::Serialize;
use std::collections::HashSet;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::net::TcpStream;
use tokio::process::Child;

mod watch;
mod world;

use world::World;

#[derive(clap::Args, Debug)]
pub struct DemoArgs {
    /// The fleet file to fly.
    #[arg(long, default_value = "fleet.toml")]
    pub fleet: PathBuf,
    /// The vehicles' GCS links listen on UDP GCS_BASE + i (PX4 SITL: 18570; 0: free ports).
    #[arg(long, default_value_t = 18570)]
    pub gcs_base: u16,
    /// ...and stream to this ground station (QGroundControl's UDP 14550); `none`: only to
    /// ground stations that talk to them.
    #[arg(long, default_value = "127.0.0.1:14550")]
    pub gcs_remote: String,
    /// Where the picture, the tlogs, the logs and summary.json go.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// Where to write summary.json (default: OUT/summary.json).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Give up after this many seconds.
    #[arg(long, default_value_t = 240.0)]
    pub timeout: f64,
    /// Kill this UAV (its autopilot goes silent and it stays where it is) …
    #[arg(long, requires = "at")]
    pub kill_uav: Option<u32>,
    /// … this many seconds after the start.
    #[arg(long)]
    pub at: Option<f64>,
    /// Fly a random scenario of the same kind (the fleet file's UAVs and tuning, new obstacles,
    /// starts and goals) generated from this seed; it is written to OUT/fleet.toml.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Which controller the bridges fly (default: the fleet file's [policy] controller).
    #[arg(long, value_name = "policy|fallback")]
    pub controller: Option<ControllerKind>,
    /// The model directory, overriding the fleet file's [policy] model.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Fly without the motherships (the bridges' own fleet-file goals, fallback autonomy).
    #[arg(long)]
    pub no_mothership: bool,
    /// Kill the primary mothership (SIGKILL) at `--at` seconds (or `--kill-mothership-at`): the
    /// backup takes over. A tap on the relay then audits the journal the kill left and the
    /// backup's takeover against everything the UAVs acknowledged (`journal_audit`).
    #[arg(long, conflicts_with = "no_mothership")]
    pub kill_mothership: bool,
    /// When to kill the primary, if not at `--at` (so a UAV can be killed at another time).
    #[arg(long, requires = "kill_mothership")]
    pub kill_mothership_at: Option<f64>,
    /// Start the killed primary again this many seconds after the kill, on its journal: it
    /// resumes, hears the backup's higher term and steps down.
    #[arg(long, requires = "kill_mothership")]
    pub restart_mothership_after: Option<f64>,
    /// Keep the motherships (and their fleet map) up this many seconds after the mission ends.
    #[arg(long, value_name = "S")]
    pub hold_open: Option<f64>,
    /// Fly the swarm link unsigned (a lab comparison: anyone who can send to it steers the swarm).
    /// By default the demo signs it with a fresh key in OUT/swarm.key, named by the OUT/fleet.toml
    /// flown.
    #[arg(long)]
    pub unsigned: bool,
    /// Sign the swarm link (the default; kept so older command lines work).
    #[arg(long, hide = true, conflicts_with = "unsigned")]
    pub sign: bool,
    /// At this many seconds a rogue endpoint sends every UAV a reassignment to a far corner,
    /// unsigned and signed with a wrong key (signed, both must be refused and counted; with
    /// `--unsigned` the rogue takes the swarm over).
    #[arg(long)]
    pub rogue_at: Option<f64>,
    /// Impair the swarm link at the relay (loss, latency, jitter, duplication, reordering, a cut).
    #[command(flatten)]
    pub impair: crate::impair_cmd::SwarmImpairArgs,
    /// Cut a UAV's PX4 link; spray garbage at every socket.
    #[command(flatten)]
    pub chaos: crate::demo_chaos::ChaosArgs,
}

/// One row of the results table and of `summary.json`: the world's ground truth for the UAV and
/// how its bridge process ended.
#[derive(Debug, Clone, Serialize)]
pub struct UavResult {
    #[serde(flatten)]
    pub metrics: laei_sim::UavMetrics,
    pub bridge_exit: Option<i32>,
}

#[derive(Debug, Serialize)]
struct Summary {
    fleet: String,
    controller: String,
    /// The swarm link was signed (the default; `--unsigned` turns it off).
    signed: bool,
    ok: bool,
    wall_time_s: f64,
    collisions: u64,
    min_separation_m: Option<f64>,
    uavs: Vec<UavResult>,
    killed: Vec<u32>,
    /// The motherships: detections, recoveries, takeovers, coverage, their summaries.
    supervision: Option<crate::demo_supervisors::SupervisionSummary>,
    /// The goal each UAV flew to at the end (its bridge's last assignment), fleet order.
    final_goals: Vec<[f64; 2]>,
    /// What the relay did to the swarm link (`--swarm-*`), if anything.
    swarm_impairment: Option<serde_json::Value>,
    /// The relay's own load: datagrams in, copies sent on, and what the kernel dropped at its
    /// socket because the relay was behind (a harness limit, not the swarm's).
    relay: serde_json::Value,
    /// `--cut-px4`: the cut, and how the cut UAV's bridge ended.
    px4_cut: Option<serde_json::Value>,
    /// `--garbage-at`: what was sprayed and what each process counted and dropped.
    garbage: Option<serde_json::Value>,
    /// `--kill-mothership`: the journal and the backup checked against what was acknowledged.
    journal_audit: Option<crate::demo_journal::Audit>,
}

/// `OUT/.demo.lock` with this process's id, while a demo writes OUT: a second demo on the same
/// directory is refused instead of overwriting the first one's logs and summary. A lock left by
/// a process that is gone is taken over.
#[derive(Debug)]
struct OutLock(PathBuf);

impl OutLock {
    fn take(out: &Path) -> Result<Self> {
        let path = out.join(".demo.lock");
        if let Ok(text) = std::fs::read_to_string(&path)
            && let Ok(pid) = text.trim().parse::<u32>()
            && pid != std::process::id()
            && Path::new(&format!("/proc/{pid}")).exists()
        {
            bail!(
                "another laei demo (pid {pid}) is writing {}: wait for it, or pass --out DIR",
                out.display()
            );
        }
        std::fs::write(&path, std::process::id().to_string())
            .with_context(|| format!("write {}", path.display()))?;
        Ok(Self(path))
    }
}

impl Drop for OutLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

pub(crate) async fn control(
    addr: SocketAddr,
    request: &serde_json::Value,
) -> Result<serde_json::Value> {
    let stream = TcpStream::connect(addr)
        .await
        .context("mock control socket")?;
    let (rd, mut wr) = stream.into_split();
    wr.write_all(format!("{request}\n").as_bytes()).await?;
    let mut line = String::new();
    BufReader::new(rd).read_line(&mut line).await?;
    serde_json::from_str(&line).with_context(|| format!("mock answered {line:?}"))
}

/// Flies the demo: the run prepared, the world started, the flight watched, then the results
/// judged and written.
pub async fn run(a: DemoArgs) -> Result<()> {
    let s = Setup::prepare(&a)?;
    let mut world = World::start(&a, &s).await?;
    let watched = watch::watch(&a, &s, &mut world).await?;
    finish(&a, &s, world, watched).await
}

/// What a run flies, settled before anything starts: the fleet file flown (the one named, or a
/// copy in OUT), the controller and its model, the faults asked for, and OUT locked.
struct Setup {
    fleet: Fleet,
    fleet_path: PathBuf,
    controller: ControllerKind,
    model: PathBuf,
    exe: PathBuf,
    /// What the relay does to the swarm link.
    impair: crate::impair::ImpairParams,
    px4_cut: Option<crate::demo_chaos::Px4Cut>,
    kill_mothership_at: Option<f64>,
    /// The UAVs `--kill-uav` kills (their bridges need not exit).
    killed: HashSet<u32>,
    started: Instant,
    started_unix: f64,
    /// Held for the whole run; dropped last.
    _lock: OutLock,
}

impl Setup {
    /// Checks the arguments, loads the fleet, takes OUT, writes the fleet file flown and loads
    /// the model once, so that a bad one fails before anything flies.
    fn prepare(a: &DemoArgs) -> Result<Self> {
        let impair = a.impair.params()?;
        a.chaos.check()?;
        let kill_mothership_at = a.kill_mothership_at.or(a.at);
        if a.kill_mothership && kill_mothership_at.is_none() {
            bail!("--kill-mothership needs --at or --kill-mothership-at");
        }
        let mut fleet = load_fleet(&a.fleet)?;
        let px4_cut = a.chaos.px4_cut(&fleet)?;
        std::fs::create_dir_all(&a.out).with_context(|| format!("create {}", a.out.display()))?;
        let lock = OutLock::take(&a.out)?;
        // An earlier run's readiness is not this one's (removed only once OUT is ours).
        let _ = std::fs::remove_file(a.out.join(READY_FILE));
        let fleet_path = fleet_for_run(a, &mut fleet)?;
        let started_unix = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs_f64())
            .unwrap_or(0.0);
        let controller = a.controller.unwrap_or(fleet.policy.controller);
        // Resolved against the fleet file the user named (a seeded fleet is written elsewhere),
        // and loaded once here so a bad model fails before anything flies.
        let model = std::path::absolute(fleet.model_dir(&a.fleet, a.model.as_deref()))
            .context("model path")?;
        if controller == ControllerKind::Policy {
            laei_policy::Policy::load_for_flight(&model)?;
        }
        let exe = std::env::current_exe().context("own executable")?;
        let started = Instant::now();
        Ok(Self {
            fleet,
            fleet_path,
            controller,
            model,
            exe,
            impair,
            px4_cut,
            kill_mothership_at,
            killed: a.kill_uav.into_iter().collect(),
            started,
            started_unix,
            _lock: lock,
        })
    }
}

/// After the flight: the world ended, the motherships held open (`--hold-open`) and stopped, the
/// results judged, printed, drawn and written to `summary.json`; an error if the mission failed.
async fn finish(a: &DemoArgs, s: &Setup, mut w: World, watched: watch::Watched) -> Result<()> {
    let watch::Watched {
        exits,
        timed_out,
        spray,
    } = watched;
    let (final_status, report) =
        end_world(w.ready.control, &mut w.mock, &mut w.bridges, &exits).await?;

    if let (Some(hold), Some(sv)) = (a.hold_open, w.supervisors.as_ref())
        && hold > 0.0
    {
        if let Some(admin) = sv.admin() {
            eprintln!("the fleet map stays up for {hold:.0} s: http://{admin}/");
        }
        tokio::time::sleep(Duration::from_secs_f64(hold)).await;
    }
    let supervision = match w.supervisors.as_mut() {
        Some(sv) => Some(sv.stop(s.started_unix).await),
        None => None,
    };
    let final_goals = final_goals(&s.fleet, &a.out);
    let results = evaluate(&s.fleet, &report, &exits, &final_goals);
    let chaos = ChaosReports::gather(
        a,
        s,
        spray,
        &final_status,
        supervision.as_ref(),
        &w.relay.wire_log,
    )
    .await;
    print_table(&s.fleet, &results);
    if let Some(sv) = &supervision {
        println!(
            "supervision: {} detection(s), {} recovery(ies), {} takeover(s), {} step-down(s)",
            sv.detections, sv.recoveries, sv.takeovers, sv.step_downs
        );
        for e in &sv.events {
            println!("  {e}");
        }
        println!();
    }
    let ok = verdict(a, s, &results, timed_out, &chaos, supervision.as_ref());
    if timed_out {
        println!("timed out after {:.0} s", a.timeout);
    }
    draw_trajectories(
        &s.fleet,
        &final_goals,
        supervision.as_ref(),
        &report,
        &a.out,
    )?;
    let summary = Summary {
        fleet: s.fleet_path.display().to_string(),
        controller: s.controller.to_string(),
        signed: !s.fleet.swarm.key_file.is_empty(),
        ok,
        wall_time_s: s.started.elapsed().as_secs_f64(),
        collisions: results.iter().map(|r| r.metrics.collisions).sum(),
        min_separation_m: results
            .iter()
            .filter_map(|r| r.metrics.min_separation_m)
            .reduce(f64::min),
        uavs: results,
        killed: s.killed.iter().copied().collect(),
        supervision,
        final_goals: final_goals.iter().map(|g| [g.x, g.y]).collect(),
        swarm_impairment: impairment_json(
            &s.impair,
            a.impair.swarm_cut_supervisors,
            &w.relay.stats,
        ),
        relay: relay_json(&w.relay),
        px4_cut: chaos.px4_cut,
        garbage: chaos.garbage,
        journal_audit: chaos.journal_audit,
    };
    let json_path = a.json.clone().unwrap_or_else(|| a.out.join("summary.json"));
    std::fs::write(&json_path, serde_json::to_vec_pretty(&summary)?)
        .with_context(|| format!("write {}", json_path.display()))?;
    println!(
        "wrote {} (summary.json, trajectories.svg/.png, vehicle-N.tlog, logs) in {:.1} s",
        a.out.display(),
        summary.wall_time_s
    );
    if !ok {
        bail!(
            "mission failed: see the table above and {}",
            a.out.display()
        );
    }
    Ok(())
}

/// The chaos runs' parts of the summary: the PX4 cut (`--cut-px4`), the garbage (`--garbage-at`)
/// and the journal audit (`--kill-mothership`).
struct ChaosReports {
    px4_cut: Option<serde_json::Value>,
    garbage: Option<serde_json::Value>,
    journal_audit: Option<crate::demo_journal::Audit>,
}

impl ChaosReports {
    /// Each report asked for, the garbage's once its spray is over.
    async fn gather(
        a: &DemoArgs,
        s: &Setup,
        spray: Option<tokio::task::JoinHandle<crate::demo_chaos::GarbageSent>>,
        final_status: &serde_json::Value,
        supervision: Option<&crate::demo_supervisors::SupervisionSummary>,
        wire_log: &crate::demo_journal::SharedWireLog,
    ) -> Self {
        let px4_cut = s
            .px4_cut
            .map(|c| crate::demo_chaos::cut_report(&c, &a.out, final_status));
        let garbage = match spray {
            Some(h) => Some(crate::demo_chaos::garbage_report(
                h.await.unwrap_or_default(),
                &s.fleet,
                &a.out,
                final_status,
                supervision,
            )),
            None => None,
        };
        let journal_audit = if a.kill_mothership {
            journal_audit(supervision, wire_log, &s.fleet, &a.out)
        } else {
            None
        };
        Self {
            px4_cut,
            garbage,
            journal_audit,
        }
    }
}

/// Whether the mission succeeded: in time, no collision, every UAV at its goal (or killed) and
/// its bridge done, every chaos check passed, and the motherships' takeover and recovery seen
/// where a fault asked for them.
fn verdict(
    a: &DemoArgs,
    s: &Setup,
    results: &[UavResult],
    timed_out: bool,
    chaos: &ChaosReports,
    supervision: Option<&crate::demo_supervisors::SupervisionSummary>,
) -> bool {
    let cut_uav = s.px4_cut.map(|c| c.uav);
    let flown = !timed_out
        && results.iter().all(|r| {
            let m = &r.metrics;
            // The cut UAV belongs to PX4's failsafe: it must not collide, its bridge must have
            // yielded (exit 3) and PX4 must have landed it; it need not reach its goal.
            if Some(m.id) == cut_uav {
                return m.collisions == 0 && r.bridge_exit == Some(3);
            }
            m.collisions == 0 && (m.reached || m.killed) && (m.killed || r.bridge_exit == Some(0))
        });
    let chaos_ok = chaos.journal_audit.as_ref().is_none_or(|j| j.ok)
        && chaos
            .garbage
            .as_ref()
            .is_none_or(|g| g["every_process_survived"].as_bool() == Some(true));
    flown
        && chaos_ok
        && (!a.kill_mothership || supervision.is_some_and(|s| s.takeovers >= 1))
        && ((a.kill_uav.is_none() && cut_uav.is_none())
            || a.no_mothership
            || supervision.is_some_and(|s| s.recoveries >= 1)
            // A primary killed after its recovery leaves no summary, only its journal.
            || chaos
                .journal_audit
                .as_ref()
                .is_some_and(|j| !j.journal_failed.is_empty()))
}

/// The fleet file, its named files checked, with those names made absolute so every copy of the
/// file written into OUT (a seeded scenario, a fresh key) still finds them.
fn load_fleet(path: &Path) -> Result<Fleet> {
    let mut fleet = Fleet::load(path)?;
    // A missing key or token file, named now rather than as a supervisor that never got ready.
    fleet.check_files(path)?;
    for file in [
        &mut fleet.swarm.key_file,
        &mut fleet.mothership.admin_token_file,
    ] {
        if !file.trim().is_empty() {
            *file = std::path::absolute(laei_config::relative_to(path, file))
                .context("absolute path")?
                .display()
                .to_string();
        }
    }
    Ok(fleet)
}

/// The fleet file the run flies: the one named, or a copy in OUT with the seed's scenario, a
/// fresh swarm key (signed by default) or the link unsigned (`--unsigned`).
fn fleet_for_run(a: &DemoArgs, fleet: &mut Fleet) -> Result<PathBuf> {
    let fleet_path = match a.seed {
        Some(seed) => {
            *fleet = laei_sim::random_fleet::random_fleet(fleet, seed);
            fleet
                .validate()
                .with_context(|| format!("scenario of seed {seed}"))?;
            let path = a.out.join("fleet.toml");
            std::fs::write(&path, fleet.to_toml())
                .with_context(|| format!("write {}", path.display()))?;
            path
        }
        None => a.fleet.clone(),
    };
    let fleet_path = if !a.unsigned && fleet.swarm.key_file.is_empty() {
        let key = std::path::absolute(a.out.join("swarm.key")).context("key path")?;
        let _ = std::fs::remove_file(&key);
        laei_proto::SigningKey::write_new(&key)?;
        fleet.swarm.key_file = key.display().to_string();
        let path = a.out.join("fleet.toml");
        std::fs::write(&path, fleet.to_toml())
            .with_context(|| format!("write {}", path.display()))?;
        path
    } else if a.unsigned && (!fleet.swarm.key_file.is_empty() || !fleet.swarm.allow_unsigned) {
        // Asked for: the bridges and motherships would refuse an unsigned link otherwise.
        fleet.swarm.key_file.clear();
        fleet.swarm.allow_unsigned = true;
        let path = a.out.join("fleet.toml");
        std::fs::write(&path, fleet.to_toml())
            .with_context(|| format!("write {}", path.display()))?;
        path
    } else {
        fleet_path
    };
    if fleet.swarm.key_file.is_empty() {
        eprintln!("swarm link UNSIGNED (--unsigned): anyone who can send to it steers the swarm");
    } else {
        eprintln!("swarm link signed with {}", fleet.swarm.key_file);
    }
    Ok(fleet_path)
}

/// The mock's last status and its ground-truth report; then the mock is shut down and every
/// bridge still running is killed.
async fn end_world(
    control_addr: SocketAddr,
    mock: &mut Child,
    bridges: &mut [(u32, Child)],
    exits: &[Option<i32>],
) -> Result<(serde_json::Value, WorldReport)> {
    let final_status = control(control_addr, &serde_json::json!({"cmd": "status"})).await?;
    let report_json = control(control_addr, &serde_json::json!({"cmd": "report"})).await?;
    let report: WorldReport = serde_json::from_value(report_json).context("mock report")?;
    let _ = control(control_addr, &serde_json::json!({"cmd": "shutdown"})).await;
    let _ = tokio::time::timeout(Duration::from_secs(5), mock.wait()).await;
    for (i, (_, child)) in bridges.iter_mut().enumerate() {
        if exits[i].is_none() {
            let _ = child.start_kill();
            let _ = child.wait().await;
        }
    }
    Ok((final_status, report))
}

/// The relay's counters and its socket's kernel drops, for the summary; printed when the kernel
/// dropped any.
fn relay_json(relay: &world::Relay) -> serde_json::Value {
    let st = relay.stats.lock().map(|g| *g).unwrap_or_default();
    let drops = crate::procfs::udp_drops(relay.addr.port());
    if let Some(d) = drops.filter(|d| *d > 0) {
        println!(
            "swarm relay: {d} datagrams dropped by the kernel at its socket (the relay fell \
             behind its load; copies sent on: {})",
            st.delivered
        );
    }
    serde_json::json!({ "copies_in": st.received, "copies_sent": st.delivered, "kernel_drops": drops })
}

/// What the relay did to the swarm link, for the summary (`None` on a clear link).
fn impairment_json(
    impair: &crate::impair::ImpairParams,
    cut_supervisors_only: bool,
    relay_stats: &crate::impair_cmd::SharedStats,
) -> Option<serde_json::Value> {
    (!impair.is_clear()).then(|| {
        let st = relay_stats.lock().map(|g| *g).unwrap_or_default();
        serde_json::json!({
            "loss": impair.loss,
            "latency_ms": impair.latency.as_secs_f64() * 1e3,
            "jitter_ms": impair.jitter.as_secs_f64() * 1e3,
            "duplicate": impair.duplicate,
            "reorder": impair.reorder,
            "cut": impair.cut.map(|(a, l)| [a.as_secs_f64(), l.as_secs_f64()]),
            "cut_supervisors_only": cut_supervisors_only,
            "received": st.received, "lost": st.lost, "cut_dropped": st.cut,
            "duplicated": st.duplicated, "reordered": st.reordered, "delivered": st.delivered,
        })
    })
}

/// After a `--kill-mothership`: the audit of the journal the kill left against what the UAVs
/// acknowledged on the wire before it (printed, and for the summary).
fn journal_audit(
    supervision: Option<&crate::demo_supervisors::SupervisionSummary>,
    wire_log: &crate::demo_journal::SharedWireLog,
    fleet: &Fleet,
    out: &Path,
) -> Option<crate::demo_journal::Audit> {
    let s = supervision?;
    let killed_at = s.primary_killed_at_unix?;
    let log = wire_log
        .lock()
        .map(|mut g| std::mem::take(&mut *g))
        .unwrap_or_default();
    let j = crate::demo_journal::audit(
        &log,
        fleet.mothership.primary_sysid,
        killed_at,
        &out.join("primary.journal.at-kill.json"),
        s.backup.as_ref(),
    );
    println!(
        "journal audit: acknowledged epoch {} before the kill; journal epoch {:?}, backup took over at epoch {:?}; {}",
        j.acked_epoch,
        j.journal_epoch,
        j.backup_epoch,
        if j.ok {
            "nothing lost".to_string()
        } else {
            format!("LOST: {}", j.losses.join("; "))
        }
    );
    Some(j)
}

/// `trajectories.svg`/`.png`: the flown paths against the goals each UAV ended with, the fleet
/// file's goals beside them, the supervisor's events (not its pairwise passes) as notes.
fn draw_trajectories(
    fleet: &Fleet,
    final_goals: &[laei_transforms::VmasPos],
    supervision: Option<&crate::demo_supervisors::SupervisionSummary>,
    report: &WorldReport,
    out: &Path,
) -> Result<()> {
    let mut shown = fleet.clone();
    for (u, g) in shown.uavs.iter_mut().zip(final_goals) {
        u.goal = [g.x, g.y];
    }
    let notes = crate::plot::Notes {
        fleet_goals: fleet.uavs.iter().map(|u| u.goal).collect(),
        lines: supervision
            .map(|s| {
                s.events
                    .iter()
                    .filter(|e| !e.contains("pairwise"))
                    .cloned()
                    .collect()
            })
            .unwrap_or_default(),
    };
    crate::plot::trajectories(
        &shown,
        &notes,
        report,
        &out.join("trajectories.svg"),
        &out.join("trajectories.png"),
    )
}

/// Each UAV's last assignment, from its bridge's summary (the fleet file's goal without one).
fn final_goals(fleet: &Fleet, out: &Path) -> Vec<laei_transforms::VmasPos> {
    fleet
        .uavs
        .iter()
        .map(|u| {
            std::fs::read(out.join(format!("bridge-{}.json", u.id)))
                .ok()
                .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
                .and_then(|v| {
                    let g = v["final_goal"].as_array()?;
                    Some(laei_transforms::VmasPos::new(
                        g.first()?.as_f64()?,
                        g.get(1)?.as_f64()?,
                    ))
                })
                .unwrap_or_else(|| u.goal())
        })
        .collect()
}

fn evaluate(
    fleet: &Fleet,
    report: &WorldReport,
    exits: &[Option<i32>],
    goals: &[laei_transforms::VmasPos],
) -> Vec<UavResult> {
    laei_sim::evaluate_against(fleet, report, goals)
        .into_iter()
        .enumerate()
        .map(|(i, metrics)| UavResult {
            metrics,
            bridge_exit: exits.get(i).copied().flatten(),
        })
        .collect()
}

fn print_table(fleet: &Fleet, rows: &[UavResult]) {
    let opt = |x: Option<f64>, p: usize| x.map_or("-".to_string(), |v| format!("{v:.p$}"));
    println!(
        "\n{} — {} UAVs, {} obstacles",
        fleet.mission.name,
        fleet.uavs.len(),
        fleet.obstacles.len()
    );
    println!(
        "{:>4} {:>8} {:>8} {:>10} {:>10} {:>12} {:>10}  note",
        "uav", "reached", "time_s", "path_m", "min_sep_m", "min_clear_m", "collisions"
    );
    for r in rows.iter().map(|r| &r.metrics) {
        let note = if r.killed {
            "killed by fault injection".to_string()
        } else {
            r.final_mode.clone()
        };
        println!(
            "{:>4} {:>8} {:>8} {:>10.1} {:>10} {:>12} {:>10}  {}",
            r.id,
            if r.reached { "yes" } else { "NO" },
            opt(r.time_s, 1),
            r.path_length_m,
            opt(r.min_separation_m, 2),
            opt(r.min_obstacle_clearance_m, 2),
            r.collisions,
            note
        );
    }
    println!();
}

/// `OUT/ready.json`, written (atomically) once the motherships are up, for whoever started the
/// demo: its pid, the supervisors' admin APIs (primary first) and the fleet map's address. A
/// harness or test reads this instead of the log lines meant for people.
fn write_ready(out: &Path, admins: &[String], fleet_map: Option<&str>) -> Result<()> {
    let ready = serde_json::json!({
        "pid": std::process::id(),
        "admins": admins,
        "fleet_map": fleet_map,
    });
    let tmp = out.join(".ready.json.tmp");
    std::fs::write(&tmp, serde_json::to_vec_pretty(&ready)?)
        .with_context(|| format!("write {}", tmp.display()))?;
    std::fs::rename(&tmp, out.join(READY_FILE)).context("ready.json")
}

/// The demo's readiness file in its output directory ([`write_ready`]).
pub const READY_FILE: &str = "ready.json";
