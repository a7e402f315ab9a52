//! The mock's options, the synthetic `--vehicles N` fleet and option checks.

use crate::MockError;
use laei_config::Fleet;
use std::path::PathBuf;
use std::time::Duration;

/// Faults to inject.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Faults {
    /// (vehicle index, at s): the vehicle goes silent and freezes in place.
    pub kill: Vec<(usize, f64)>,
    /// (vehicle index, at s, for s): everything dropped both ways in that window.
    pub cut: Vec<(usize, f64, f64)>,
    /// Each datagram, either direction, is dropped with this probability (%).
    pub loss_pct: f64,
    /// Added to every datagram, either direction (ms).
    pub latency_ms: f64,
    /// Seeds the loss draws.
    pub seed: u64,
    /// Overrides the simulated battery's drain (fraction of a full battery per second; default
    /// [`crate::VehicleParams`]' 0.001, empty after ~17 min). Soak runs lower it, as PX4 SITL's
    /// `SIM_BAT_DRAIN` does, so long flights are not ended by the battery failsafe.
    pub battery_drain_per_s: Option<f64>,
}

/// How to run the mock.
#[derive(Debug, Clone, PartialEq)]
pub struct MockOptions {
    pub fleet: Fleet,
    /// Vehicle i listens on `127.0.0.1:(listen_base + i)`; 0 binds ephemeral ports.
    pub listen_base: u16,
    /// Vehicle i streams to `remote_host:(remote_base + i)` from boot, as PX4 SITL does;
    /// `remote_base` 0 streams only to whoever has talked to the vehicle.
    pub remote_host: String,
    pub remote_base: u16,
    /// Vehicle i's GCS link listens on `127.0.0.1:(gcs_listen_base + i)` (PX4 SITL: 18570);
    /// 0 binds ephemeral ports. A fixed port that is taken falls back to a free one.
    pub gcs_listen_base: u16,
    /// Every vehicle's GCS link streams to this `HOST:PORT` from boot (PX4 SITL:
    /// `127.0.0.1:14550`); `none` or port 0: only to peers that have talked to it.
    pub gcs_remote: String,
    /// TCP address of the control socket.
    pub control: String,
    /// Writes `vehicle-<id>.tlog` per vehicle when set.
    pub tlog_dir: Option<PathBuf>,
    pub physics_hz: f64,
    pub faults: Faults,
    /// Stops by itself after this long.
    pub duration: Option<Duration>,
    /// Overrides how long after boot PX4's pre-arm checks pass ([`crate::VehicleParams`]'
    /// `prearm_s`, 2 s as the recordings show; 0 = ready at boot).
    pub prearm_s: Option<f64>,
}

impl MockOptions {
    /// PX4 SITL's ports (listen 14580 + i, stream to 14540 + i; GCS link 18570 + i → 14550) for
    /// `fleet`.
    pub fn new(fleet: Fleet) -> Self {
        Self {
            fleet,
            listen_base: 14580,
            remote_host: "127.0.0.1".into(),
            remote_base: 14540,
            gcs_listen_base: 18570,
            gcs_remote: "127.0.0.1:14550".into(),
            control: "127.0.0.1:0".into(),
            tlog_dir: None,
            physics_hz: 100.0,
            faults: Faults::default(),
            duration: None,
            prearm_s: None,
        }
    }

    /// A synthetic fleet of `n` UAVs (clamped to 1..=250) on a 3 m grid around the origin, goals
    /// mirrored through it, no obstacles; for `--vehicles N`.
    pub fn for_vehicles(n: usize) -> Self {
        Self::new(synthetic_fleet(n.clamp(1, 250)))
    }
}

fn synthetic_fleet(n: usize) -> Fleet {
    let cols = (n as f64).sqrt().ceil() as usize;
    let rows = n.div_ceil(cols);
    let spacing = 0.3;
    let half = |k: usize| (k as f64 - 1.0) / 2.0 * spacing;
    let extent = (half(cols).max(half(rows)) + 0.2).max(1.5);
    let uavs = (0..n)
        .map(|i| {
            let (c, r) = (i % cols, i / cols);
            let start = [
                c as f64 * spacing - half(cols),
                r as f64 * spacing - half(rows),
            ];
            laei_config::Uav {
                id: i as u32 + 1,
                sysid: None,
                px4: format!("udpin:0.0.0.0:{}", 14540 + i),
                swarm: "0.0.0.0:0".into(),
                start,
                goal: [-start[0], -start[1]],
            }
        })
        .collect();
    Fleet {
        mission: laei_config::Mission {
            bounds: [-extent, -extent, extent, extent],
            ..Default::default()
        },
        transform: Default::default(),
        guidance: Default::default(),
        control: Default::default(),
        px4: Default::default(),
        swarm: Default::default(),
        policy: Default::default(),
        // Ids 1..=250 may all be vehicles: the supervisors take the two ids above them.
        mothership: laei_config::MothershipConfig {
            primary_sysid: 252,
            backup_sysid: 253,
            ..Default::default()
        },
        uavs,
        obstacles: Vec::new(),
    }
}

pub(crate) fn check_options(o: &MockOptions) -> Result<(), MockError> {
    let bad = |s: String| Err(MockError::Invalid(s));
    if !(o.physics_hz.is_finite() && o.physics_hz >= 1.0 && o.physics_hz <= 10_000.0) {
        return bad(format!("physics_hz = {}: must be 1..=10000", o.physics_hz));
    }
    if let Some(d) = o.faults.battery_drain_per_s
        && !(d.is_finite() && (0.0..=1.0).contains(&d))
    {
        return bad(format!("battery_drain_per_s = {d}: must be 0..=1"));
    }
    if let Some(p) = o.prearm_s
        && !(p.is_finite() && (0.0..=3600.0).contains(&p))
    {
        return bad(format!("prearm_s = {p}: must be 0..=3600"));
    }
    if !(0.0..=100.0).contains(&o.faults.loss_pct) {
        return bad(format!("loss_pct = {}: must be 0..=100", o.faults.loss_pct));
    }
    if !(o.faults.latency_ms.is_finite() && o.faults.latency_ms >= 0.0) {
        return bad(format!("latency_ms = {}: must be ≥ 0", o.faults.latency_ms));
    }
    super::gcs_link::parse_remote(&o.gcs_remote)?;
    let n = o.fleet.uavs.len();
    for &(i, at) in &o.faults.kill {
        if i >= n || !at.is_finite() || at < 0.0 {
            return bad(format!("kill ({i}, {at}): no such vehicle or bad time"));
        }
    }
    for &(i, at, dur) in &o.faults.cut {
        if i >= n || !at.is_finite() || at < 0.0 || !dur.is_finite() || dur < 0.0 {
            return bad(format!(
                "cut ({i}, {at}, {dur}): no such vehicle or bad time"
            ));
        }
    }
    Ok(())
}
