//! `laei bench`: the numbers issue #2 asks for, measured on this machine, printed as one table.
//!
//! 1. Bridge control-loop latency, state in → setpoint out: the core handles a
//!    `LOCAL_POSITION_NED`, runs the control step (controller + safety filter, four neighbours,
//!    eight obstacles) and the setpoint is encoded as MAVLink bytes. In-process, many iterations.
//! 2. Setpoint period jitter at 50 Hz: a real `laei bridge` process flies one vehicle of a real
//!    `laei mock-px4` process for `--seconds`; the mock's tlog timestamps each setpoint on arrival.
//!    The bridge's CPU % and peak RSS come from /proc over the same run.
//! 3. The mock's real-time factor with 100 vehicles: `laei mock-px4 --vehicles 100` runs for
//!    `--mock-seconds`; its report gives simulated seconds per wall second (≥ 1 keeps up).
//! 4. The learned policy per control step for 1, 5 and 100 agents, tract beside onnxruntime
//!    ([`crate::bench_policy`]).

use anyhow::{Context, Result};
use laei_bridge::controller::CircleObstacle;
use laei_bridge::{Bridge, BridgeConfig};
use laei_config::Fleet;
use laei_link::Encoder;
use laei_link::px4::Px4Mode;
use mavlink::MavHeader;
use mavlink::dialects::common::*;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};
use tokio::process::Command;

#[derive(clap::Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub struct BenchArgs {
    #[command(subcommand)]
    pub cmd: Option<BenchCmd>,
    /// Length of the setpoint-jitter run (the issue asks for 60).
    #[arg(long, default_value_t = 60.0)]
    pub seconds: f64,
    /// Length of the 100-vehicle mock run.
    #[arg(long, default_value_t = 20.0)]
    pub mock_seconds: f64,
    /// Vehicles in the mock run.
    #[arg(long, default_value_t = 100)]
    pub vehicles: usize,
    /// Control-loop iterations for the latency figure.
    #[arg(long, default_value_t = 20_000)]
    pub iterations: usize,
    #[arg(long, default_value = "out/bench")]
    pub out: PathBuf,
    /// Only the policy part (per-step latency with tract and onnxruntime).
    #[arg(long)]
    pub policy_only: bool,
    /// The model the policy part times.
    #[arg(long, default_value = "models/laei")]
    pub model: PathBuf,
}

#[derive(clap::Subcommand, Debug)]
pub enum BenchCmd {
    /// `laei bridge` side by side with a MAVSDK-Python script on one mock: CPU, RSS, setpoint
    /// rate and jitter on the wire (`scripts/bench-peer.sh` makes the venv and runs this).
    Peer(crate::bench_peer::PeerArgs),
    /// A process that does nothing but wake at a rate, on the bridge's runtime and setpoint
    /// clock, until stopped: what waking alone costs on this machine (`bench peer` runs one
    /// beside the bridge and reports it as the machine's floor).
    Floor(FloorArgs),
}

#[derive(clap::Args, Debug)]
pub struct FloorArgs {
    /// Wake-ups a second (the bridge's setpoint rate).
    #[arg(long, default_value_t = 50.0)]
    pub hz: f64,
}

/// `laei bench floor`: the bridge's single-thread runtime and its setpoint clock, ticking with no
/// work, until SIGINT or SIGTERM ends it.
pub async fn floor(a: FloorArgs) -> Result<()> {
    anyhow::ensure!(
        a.hz.is_finite() && a.hz > 0.0 && a.hz <= 10_000.0,
        "--hz {}: must be a rate in (0, 10000]",
        a.hz
    );
    let mut clock = laei_bridge::ticker::Ticker::new(Duration::from_secs_f64(1.0 / a.hz))?;
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())?;
    loop {
        tokio::select! {
            r = clock.tick() => { r?; }
            _ = tokio::signal::ctrl_c() => return Ok(()),
            _ = term.recv() => return Ok(()),
        }
    }
}

fn fleet_file() -> Result<Fleet> {
    Fleet::load(Path::new("fleet.toml"))
        .context("run the bench from the repository root (it reads fleet.toml)")
}

/// Drives one bridge core into its mission phase with a scripted PX4.
fn bridge_in_mission(fleet: &Fleet) -> Result<(Bridge, Duration)> {
    let mut cfg = BridgeConfig::from_fleet(fleet, 1)?;
    cfg.auto_launch = true;
    let mut b = Bridge::new(cfg);
    let px4 = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };
    let hb = |mode: Px4Mode, armed: bool| {
        let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if armed {
            base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: mode.custom_mode(),
            base_mode: base,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            ..Default::default()
        })
    };
    let ack = |command| {
        MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command,
            result: MavResult::MAV_RESULT_ACCEPTED,
            target_system: 1,
            ..Default::default()
        })
    };
    // PX4's pre-arm checks pass; on the ground until armed.
    let ready = |armed: bool| {
        if armed {
            MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
                landed_state: MavLandedState::MAV_LANDED_STATE_IN_AIR,
                ..Default::default()
            })
        } else {
            MavMessage::SYS_STATUS(SYS_STATUS_DATA {
                onboard_control_sensors_health: MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK,
                ..Default::default()
            })
        }
    };
    for msg in [
        ready(false),
        MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
            landed_state: MavLandedState::MAV_LANDED_STATE_ON_GROUND,
            ..Default::default()
        }),
    ] {
        let _ = b.on_mavlink(Duration::ZERO, &px4, &msg);
    }
    let mut t = Duration::ZERO;
    let step = Duration::from_millis(20);
    let pos = |z: f32| {
        MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
            z,
            ..Default::default()
        })
    };
    for i in 0..400u32 {
        let (mode, armed, z) = if i < 80 {
            (Px4Mode::LOITER, false, 0.0)
        } else {
            (Px4Mode::OFFBOARD, true, -5.0)
        };
        // The script plays PX4; what the core asks of it is answered by the script's timeline.
        if i % 50 == 0 {
            let _ = b.on_mavlink(t, &px4, &hb(mode, armed));
            let _ = b.on_mavlink(t, &px4, &ready(armed));
        }
        if i == 80 {
            let _ = b.on_mavlink(t, &px4, &ack(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM));
            let _ = b.on_mavlink(t, &px4, &ack(MavCmd::MAV_CMD_DO_SET_MODE));
            let _ = b.on_mavlink(t, &px4, &hb(Px4Mode::OFFBOARD, true));
        }
        let _ = b.on_mavlink(t, &px4, &pos(z));
        let _ = b.tick(t);
        t += step;
    }
    anyhow::ensure!(
        b.phase() == &laei_bridge::Phase::Mission,
        "bench could not bring the bridge into its mission: {:?}",
        b.phase()
    );
    Ok((b, t))
}

fn loop_latency(fleet: &Fleet, iterations: usize) -> Result<(f64, f64, f64)> {
    let mut fleet = fleet.clone();
    fleet.mission.timeout_s = 1e9; // the run is longer than any mission
    let fleet = &fleet;
    let (mut b, mut t) = bridge_in_mission(fleet)?;
    let px4 = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };
    let obstacles: Vec<CircleObstacle> = b.config().obstacles.clone();
    anyhow::ensure!(
        obstacles.len() == fleet.obstacles.len(),
        "obstacles missing"
    );
    let neighbours = |b: &mut Bridge, t: Duration| {
        for (k, u) in fleet.uavs.iter().skip(1).enumerate() {
            use laei_proto::dialect as ld;
            let id = u8::try_from(u.id).unwrap_or(0);
            let state = ld::MavMessage::LAEI_UAV_STATE(ld::LAEI_UAV_STATE_DATA {
                time_boot_ms: t.as_millis() as u32,
                x: (-0.6 + 0.1 * k as f64) as f32,
                y: -0.9,
                vx: 0.1,
                vy: 0.0,
                goal_x: u.goal[0] as f32,
                goal_y: u.goal[1] as f32,
                term: 0,
                epoch: 0,
                flags: ld::LaeiUavFlags::LAEI_UAV_FLAGS_OPERATIONAL
                    | ld::LaeiUavFlags::LAEI_UAV_FLAGS_PX4_LINK_OK,
                guidance_age_ds: u16::MAX,
                uav_id: id,
                goal_id: 255,
                phase: ld::LaeiPhase::LAEI_PHASE_MISSION,
                battery_remaining: -1,
                link_quality: 100,
                ..Default::default()
            });
            let _ = b.on_swarm(t, id, &state);
        }
    };
    let mut enc = Encoder::new(1, 191);
    let mut samples = Vec::with_capacity(iterations);
    let control_period = Duration::from_secs_f64(1.0 / fleet.control.rate_hz);
    let mut hb_due = t;
    for i in 0..iterations {
        t += control_period; // every iteration is a control step
        if t >= hb_due {
            hb_due = t + Duration::from_secs(1);
            let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: Px4Mode::OFFBOARD.custom_mode(),
                base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                    | MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
                autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
                ..Default::default()
            });
            let _ = b.on_mavlink(t, &px4, &hb);
        }
        neighbours(&mut b, t); // fresh neighbour states, as the swarm link delivers them
        let x = -1.2 + 0.3 * ((i % 100) as f32 / 100.0);
        let msg = MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
            x,
            y: 0.5,
            z: -5.0,
            vx: 1.0,
            ..Default::default()
        });
        let start = Instant::now();
        let _ = b.on_mavlink(t, &px4, &msg);
        let out = b.tick(t);
        let mut bytes = 0;
        for o in &out {
            if let laei_bridge::offboard::Output::Mavlink(
                m @ MavMessage::SET_POSITION_TARGET_LOCAL_NED(_),
            ) = o
            {
                bytes += enc.encode(m).len();
            }
        }
        let dt = start.elapsed().as_secs_f64() * 1e6;
        anyhow::ensure!(
            bytes > 0,
            "no setpoint came out of the control step (phase {:?})",
            b.phase()
        );
        samples.push(dt);
    }
    samples.sort_by(f64::total_cmp);
    Ok((
        crate::stats::percentile(&samples, 0.5),
        crate::stats::percentile(&samples, 0.99),
        crate::stats::percentile(&samples, 1.0),
    ))
}

struct JitterResult {
    setpoints: usize,
    rate_hz: f64,
    period_p50_ms: f64,
    jitter_p99_ms: f64,
    jitter_max_ms: f64,
    baseline_p99_ms: f64,
    baseline_max_ms: f64,
    cpu_pct: f64,
    rss_mb: f64,
    hwm_mb: f64,
}

/// The jitter run's fleet: the first vehicle of fleet.toml hovering at its goal for `seconds`,
/// flying the policy in `model` (absolute: the copy is written elsewhere, where fleet.toml's
/// relative model path would not resolve).
fn jitter_fleet(mut fleet: Fleet, seconds: f64, model: &Path) -> Result<Fleet> {
    fleet.uavs.truncate(1);
    fleet.policy.model = std::fs::canonicalize(model)
        .with_context(|| format!("policy directory {}", model.display()))?
        .display()
        .to_string();
    fleet.mission.hold_s = seconds; // hover at the goal, streaming, for the whole run
    fleet.mission.timeout_s = seconds + 60.0;
    Ok(fleet)
}

async fn jitter(seconds: f64, out: &Path, model: &Path) -> Result<JitterResult> {
    let exe = std::env::current_exe()?;
    let fleet_path = out.join("bench-fleet.toml");
    let fleet = jitter_fleet(fleet_file()?, seconds, model)?;
    std::fs::write(&fleet_path, fleet.to_toml())?;
    let mut mock = crate::launch::spawn_tied(
        crate::launch::mock_command(&exe, &fleet_path)
            .arg("--tlog-dir")
            .arg(out)
            .stderr(Stdio::null()),
    )?;
    let ready: laei_mock_px4::Ready =
        crate::launch::read_ready(&mut mock, Duration::from_secs(30)).await?;
    let v = ready.vehicles.first().context("no vehicle")?;
    let bridge_log = out.join("bench-bridge.log");
    let mut bridge = crate::launch::spawn_logged(
        Command::new(&exe)
            .args(["--log", "warn", "bridge", "--uav", "1", "--fleet"])
            .arg(&fleet_path)
            .args(["--px4", &format!("udpout:{}", v.listen)])
            .args(["--swarm-bind", "127.0.0.1:0", "--auto-launch"])
            .stdout(std::process::Stdio::null()),
        &bridge_log,
    )?;
    let pid = bridge.id().context("bridge pid")?;
    // The machine's own timer jitter over the same minute: a plain thread sleeping 20 ms.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let stop2 = stop.clone();
    let baseline = std::thread::spawn(move || {
        let mut over = Vec::new();
        while !stop2.load(std::sync::atomic::Ordering::Relaxed) {
            let t = Instant::now();
            std::thread::sleep(Duration::from_millis(20));
            over.push((t.elapsed().as_secs_f64() * 1000.0 - 20.0).max(0.0));
        }
        over.sort_by(f64::total_cmp);
        over
    });
    tokio::time::sleep(Duration::from_secs(1)).await;
    if let Some(status) = bridge.try_wait()? {
        anyhow::bail!(
            "the bridge exited at once ({status}); see {}",
            bridge_log.display()
        );
    }
    let before = crate::procfs::proc_sample(pid).context("bridge /proc")?;
    let t0 = Instant::now();
    let mut rss_max = 0;
    while t0.elapsed().as_secs_f64() < seconds {
        tokio::time::sleep(Duration::from_millis(500)).await;
        if let Some(s) = crate::procfs::proc_sample(pid) {
            rss_max = rss_max.max(s.rss_kb);
        }
    }
    let after = crate::procfs::proc_sample(pid).context("bridge /proc")?;
    let wall = t0.elapsed().as_secs_f64();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let over = baseline.join().unwrap_or_default();
    let _ = bridge.start_kill();
    let _ = bridge.wait().await;
    // A clean stop, so the mock flushes its tlog (a killed one loses what it still buffered).
    let _ = crate::demo::control(ready.control, &serde_json::json!({"cmd": "shutdown"})).await;
    if tokio::time::timeout(Duration::from_secs(5), mock.wait())
        .await
        .is_err()
    {
        let _ = mock.start_kill();
        let _ = mock.wait().await;
    }
    let tlog = std::fs::read(out.join(format!("vehicle-{}.tlog", v.id))).context("mock tlog")?;
    let (frames, _) = laei_link::tlog::read_tlog(&tlog);
    let times: Vec<f64> = frames
        .iter()
        .filter(|(_, f)| matches!(f.msg, MavMessage::SET_POSITION_TARGET_LOCAL_NED(_)))
        .map(|(t, _)| *t as f64 / 1000.0)
        .collect();
    anyhow::ensure!(
        times.len() > 100,
        "only {} setpoints recorded (see {})",
        times.len(),
        bridge_log.display()
    );
    let mut periods: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
    periods.sort_by(f64::total_cmp);
    let nominal = 1000.0 / fleet.control.setpoint_rate_hz;
    let mut dev: Vec<f64> = periods.iter().map(|p| (p - nominal).abs()).collect();
    dev.sort_by(f64::total_cmp);
    let span = (times[times.len() - 1] - times[0]) / 1000.0;
    Ok(JitterResult {
        setpoints: times.len(),
        rate_hz: (times.len() - 1) as f64 / span,
        period_p50_ms: crate::stats::percentile(&periods, 0.5),
        jitter_p99_ms: crate::stats::percentile(&dev, 0.99),
        jitter_max_ms: crate::stats::percentile(&dev, 1.0),
        baseline_p99_ms: crate::stats::percentile(&over, 0.99),
        baseline_max_ms: crate::stats::percentile(&over, 1.0),
        cpu_pct: 100.0 * (after.cpu_s - before.cpu_s) / wall,
        rss_mb: rss_max as f64 / 1024.0,
        hwm_mb: after.hwm_kb as f64 / 1024.0,
    })
}

async fn mock_rtf(vehicles: usize, seconds: f64, out: &Path) -> Result<(f64, f64)> {
    let exe = std::env::current_exe()?;
    let report = out.join("mock-100.json");
    let mut mock = crate::launch::spawn_tied(
        Command::new(&exe)
            .args([
                "mock-px4",
                "--listen-base",
                "0",
                "--remote-base",
                "47000", // closed loopback ports: the send path runs, nothing listens
                "--vehicles",
                &vehicles.to_string(),
                "--duration",
                &seconds.to_string(),
                "--report",
            ])
            .arg(&report)
            .stdout(Stdio::piped())
            .stderr(Stdio::null()),
    )?;
    let _: laei_mock_px4::Ready =
        crate::launch::read_ready(&mut mock, Duration::from_secs(30)).await?;
    let pid = mock.id().context("mock pid")?;
    let before = crate::procfs::proc_sample(pid).context("mock /proc")?;
    let t0 = Instant::now();
    tokio::time::sleep(Duration::from_secs_f64(seconds * 0.9)).await;
    let after = crate::procfs::proc_sample(pid).context("mock /proc")?;
    let cpu = 100.0 * (after.cpu_s - before.cpu_s) / t0.elapsed().as_secs_f64();
    let status = mock.wait().await?;
    anyhow::ensure!(status.success(), "mock exited with {status}");
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report)?)?;
    Ok((r["real_time_factor"].as_f64().unwrap_or(f64::NAN), cpu))
}

/// How much faster than real time the mock's core can fly `n` vehicles: the world stepped at
/// 100 Hz, every due stream generated and encoded, for 10 simulated seconds.
fn world_flat_out(n: usize) -> Result<f64> {
    let fleet = laei_mock_px4::MockOptions::for_vehicles(n).fleet;
    let mut world =
        laei_mock_px4::World::from_fleet(&fleet, &laei_mock_px4::VehicleParams::default())?;
    let mut encoders: Vec<Encoder> = (0..world.len())
        .map(|i| Encoder::new(i as u8 + 1, 1))
        .collect();
    let dt = Duration::from_millis(10);
    let sim = Duration::from_secs(10);
    let mut now = Duration::ZERO;
    let mut bytes = 0usize;
    let start = Instant::now();
    while now < sim {
        now += dt;
        world.step(now, dt);
        for (i, enc) in encoders.iter_mut().enumerate() {
            if let Some(v) = world.vehicle_mut(i) {
                for m in v.streams(now) {
                    bytes += enc.encode(&m).len();
                }
            }
        }
    }
    anyhow::ensure!(bytes > 0, "the world streamed nothing");
    Ok(sim.as_secs_f64() / start.elapsed().as_secs_f64())
}

pub async fn run(a: BenchArgs) -> Result<()> {
    match a.cmd {
        Some(BenchCmd::Peer(p)) => return crate::bench_peer::run(p).await,
        Some(BenchCmd::Floor(f)) => return floor(f).await,
        None => {}
    }
    std::fs::create_dir_all(&a.out)?;
    let fleet = fleet_file()?;
    eprintln!("policy per control step: 1, 5, 100 agents, tract and onnxruntime…");
    let (policy_rows, ort_version) = crate::bench_policy::run(&a.model, a.iterations)?;
    if a.policy_only {
        crate::bench_policy::print(&policy_rows, ort_version.as_deref());
        return Ok(());
    }
    eprintln!("1/3 control-loop latency ({} iterations)…", a.iterations);
    let (p50, p99, max) = loop_latency(&fleet, a.iterations)?;
    eprintln!(
        "2/3 setpoint jitter: one bridge + mock for {:.0} s…",
        a.seconds
    );
    let j = jitter(a.seconds, &a.out, &a.model).await?;
    eprintln!(
        "3/3 mock with {} vehicles for {:.0} s…",
        a.vehicles, a.mock_seconds
    );
    let (rtf, mock_cpu) = mock_rtf(a.vehicles, a.mock_seconds, &a.out).await?;
    let flat_rtf = world_flat_out(a.vehicles)?;
    let rows = [
        (
            "bridge loop latency p50 (state in → setpoint bytes)",
            format!("{p50:.1} µs"),
            "—",
        ),
        (
            "bridge loop latency p99",
            format!("{p99:.1} µs"),
            "< 1000 µs",
        ),
        ("bridge loop latency max", format!("{max:.1} µs"), "—"),
        (
            "setpoints received by the mock",
            format!("{} at {:.2} Hz", j.setpoints, j.rate_hz),
            "50 Hz",
        ),
        (
            "setpoint period p50",
            format!("{:.2} ms", j.period_p50_ms),
            "20 ms",
        ),
        (
            "setpoint period jitter p99 |Δ − 20 ms|",
            format!("{:.2} ms", j.jitter_p99_ms),
            "< 2 ms",
        ),
        (
            "setpoint period jitter max",
            format!("{:.2} ms", j.jitter_max_ms),
            "—",
        ),
        (
            "machine baseline: sleep(20 ms) oversleep p99 / max",
            format!("{:.2} / {:.2} ms", j.baseline_p99_ms, j.baseline_max_ms),
            "(what any process here sees)",
        ),
        ("bridge CPU", format!("{:.2} %", j.cpu_pct), "—"),
        (
            "bridge RSS (max sampled / VmHWM)",
            format!("{:.1} / {:.1} MB", j.rss_mb, j.hwm_mb),
            "< 30 MB",
        ),
        (
            "mock real-time factor",
            format!(
                "{rtf:.2}× with {} vehicles ({mock_cpu:.0} % CPU)",
                a.vehicles
            ),
            "≥ 1×",
        ),
        (
            "mock world step, flat out (physics + streams + encoding)",
            format!("{flat_rtf:.1}× real time with {} vehicles", a.vehicles),
            "≥ 1×",
        ),
    ];
    println!("\n| measure | value | target |\n| --- | --- | --- |");
    for (k, v, t) in rows {
        println!("| {k} | {v} | {t} |");
    }
    crate::bench_policy::print(&policy_rows, ort_version.as_deref());
    println!(
        "\n({} s jitter run, {} s mock run, on {} cores)",
        a.seconds,
        a.mock_seconds,
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(0)
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `laei bench`'s jitter run once flew nothing: its fleet copy in `out/bench` kept
    /// fleet.toml's relative model path, so the bridge found no policy and exited at once.
    #[test]
    fn the_jitter_fleet_names_the_policy_wherever_it_is_written() -> Result<()> {
        let root = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
        let fleet = Fleet::load(&root.join("fleet.toml"))?;
        let copy = jitter_fleet(fleet, 5.0, &root.join("models/laei"))?;
        let model = Path::new(&copy.policy.model);
        assert!(model.is_absolute(), "{}", model.display());
        assert!(model.join("metadata.json").is_file());
        assert!(model.join("policy.onnx").is_file());
        assert_eq!(copy.uavs.len(), 1);
        assert_eq!(copy.mission.hold_s, 5.0);
        Ok(())
    }

    #[tokio::test]
    async fn the_floor_refuses_a_rate_that_is_not_one() {
        for hz in [0.0, -50.0, f64::NAN, f64::INFINITY, 20_000.0] {
            let e = floor(FloorArgs { hz }).await.expect_err("refused");
            assert!(e.to_string().contains("--hz"), "{e}");
        }
    }
}
