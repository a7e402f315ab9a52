//! The control socket's requests: one JSON object per line in, one JSON line out.
//!
//! | request | response |
//! | --- | --- |
//! | `{"cmd":"status"}` | `{"t", "vehicles": [{"index","id","sysid","mode","armed","landed_state","north","east","down","killed","collisions","rx_frames","rx_garbage_bytes","rx_dropped","tx_frames","lost"}], "collisions"}` (positions world NED) |
//! | `{"cmd":"kill","id":3}` | `{"ok":true}` |
//! | `{"cmd":"cut","id":3,"seconds":5}` | `{"ok":true}` |
//! | `{"cmd":"loss","percent":20}` | `{"ok":true}` |
//! | `{"cmd":"latency","ms":100}` | `{"ok":true}` |
//! | `{"cmd":"report"}` | the [`crate::WorldReport`] |
//! | `{"cmd":"shutdown"}` | `{"ok":true}`, then `run` returns |
//!
//! Anything else: `{"error": "..."}`, and the connection stays open.

use crate::World;
use crate::world::landed_name;
use serde_json::{Value, json};
use std::time::Duration;

/// The companion links' faults the control socket sets and the shell applies.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct LinkFaults {
    /// (vehicle index, from, to): the link carries nothing meanwhile.
    pub cuts: Vec<(usize, Duration, Duration)>,
    /// Share of datagrams dropped in each direction, percent.
    pub loss_pct: f64,
    /// Added to every datagram.
    pub latency: Duration,
}

/// One vehicle's companion link counters, for the status answer.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct LinkCounters {
    pub rx: laei_link::FramerStats,
    pub tx_frames: u64,
    pub lost: u64,
}

/// What a request changes besides the world and the faults.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Effect {
    None,
    Shutdown,
}

fn error(why: impl std::fmt::Display) -> (String, Effect) {
    (
        json!({ "error": why.to_string() }).to_string(),
        Effect::None,
    )
}

fn ok() -> (String, Effect) {
    (json!({ "ok": true }).to_string(), Effect::None)
}

fn number(req: &Value, key: &str) -> Result<f64, String> {
    req.get(key)
        .and_then(Value::as_f64)
        .filter(|v| v.is_finite())
        .ok_or_else(|| format!("\"{key}\" must be a number"))
}

fn vehicle_index(world: &World, req: &Value) -> Result<usize, String> {
    let id = req
        .get("id")
        .and_then(Value::as_u64)
        .ok_or("\"id\" must be a fleet UAV id")?;
    u32::try_from(id)
        .ok()
        .and_then(|id| world.index_of(id))
        .ok_or_else(|| format!("no vehicle with id {id}"))
}

/// Answers one request line at `now`, changing `world` (a kill) or `faults`; `links` are the
/// vehicles' link counters (index order) for the status.
pub(crate) fn handle(
    world: &mut World,
    faults: &mut LinkFaults,
    links: &[LinkCounters],
    now: Duration,
    line: &str,
) -> (String, Effect) {
    let req: Value = match serde_json::from_str(line) {
        Ok(v) => v,
        Err(e) => return error(format!("not JSON: {e}")),
    };
    let Some(cmd) = req.get("cmd").and_then(Value::as_str) else {
        return error("missing \"cmd\"");
    };
    let result = match cmd {
        "status" => return (status(world, links, now).to_string(), Effect::None),
        "report" => {
            return match serde_json::to_string(&world.report()) {
                Ok(s) => (s, Effect::None),
                Err(e) => error(e),
            };
        }
        "shutdown" => return (json!({ "ok": true }).to_string(), Effect::Shutdown),
        "kill" => vehicle_index(world, &req).map(|i| {
            world.kill(i);
        }),
        "cut" => vehicle_index(world, &req).and_then(|i| {
            let s = number(&req, "seconds").and_then(|s| {
                if s >= 0.0 {
                    Ok(s)
                } else {
                    Err("\"seconds\" must be ≥ 0".into())
                }
            })?;
            faults.cuts.push((i, now, now + Duration::from_secs_f64(s)));
            Ok(())
        }),
        "loss" => number(&req, "percent").and_then(|p| {
            if (0.0..=100.0).contains(&p) {
                faults.loss_pct = p;
                Ok(())
            } else {
                Err("\"percent\" must be 0..=100".into())
            }
        }),
        "latency" => number(&req, "ms").and_then(|ms| {
            if ms >= 0.0 {
                faults.latency = Duration::from_secs_f64(ms / 1000.0);
                Ok(())
            } else {
                Err("\"ms\" must be ≥ 0".into())
            }
        }),
        other => Err(format!("unknown cmd {other:?}")),
    };
    match result {
        Ok(()) => ok(),
        Err(e) => error(e),
    }
}

fn status(w: &World, links: &[LinkCounters], now: Duration) -> Value {
    let vehicles: Vec<Value> = (0..w.len())
        .filter_map(|i| {
            let v = w.vehicle(i)?;
            let p = w.world_position(i)?;
            let link = links.get(i)?;
            let rx = link.rx;
            Some(json!({
                "index": i,
                "id": w.id(i),
                "sysid": v.sysid(),
                "mode": v.mode().name(),
                "armed": v.armed(),
                "landed_state": landed_name(v.landed_state()),
                "north": p.north,
                "east": p.east,
                "down": p.down,
                "killed": w.is_killed(i),
                "collisions": w.vehicle_collisions(i),
                "rx_frames": rx.frames,
                "rx_garbage_bytes": rx.garbage_bytes,
                "rx_dropped": rx.dropped(),
                "tx_frames": link.tx_frames,
                "lost": link.lost,
            }))
        })
        .collect();
    json!({ "t": now.as_secs_f64(), "vehicles": vehicles, "collisions": w.collisions() })
}
