//! Network impairment from the command line: the `--swarm-*` flags of `laei demo` and
//! `laei relay` (the swarm link through the relay), and `laei impair`, a UDP proxy that impairs
//! any link (a PX4 link, a supervisor's) both ways. The core is [`crate::impair`].

use crate::impair::{ImpairParams, ImpairStats, Impairment};
use anyhow::{Context, Result, bail};
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::net::UdpSocket;

/// What to do to the swarm link's datagrams (each copy the relay forwards is impaired on its own).
#[derive(clap::Args, Debug, Clone, Default)]
pub struct SwarmImpairArgs {
    /// Drop this share of the swarm link's datagrams (0..1).
    #[arg(long, default_value_t = 0.0)]
    pub swarm_loss: f64,
    /// Delay every swarm datagram this long (ms).
    #[arg(long, default_value_t = 0.0)]
    pub swarm_latency_ms: f64,
    /// Plus or minus up to this much (ms), uniformly.
    #[arg(long, default_value_t = 0.0)]
    pub swarm_jitter_ms: f64,
    /// Deliver this share twice (0..1).
    #[arg(long, default_value_t = 0.0)]
    pub swarm_duplicate: f64,
    /// Hold this share back 50 ms so later datagrams overtake it (0..1).
    #[arg(long, default_value_t = 0.0)]
    pub swarm_reorder: f64,
    /// Cut the swarm link at this many seconds …
    #[arg(long, requires = "swarm_cut_for")]
    pub swarm_cut_at: Option<f64>,
    /// … for this many seconds.
    #[arg(long, requires = "swarm_cut_at")]
    pub swarm_cut_for: Option<f64>,
    /// The cut applies only to the supervisors' traffic (to and from the motherships' system
    /// ids); the UAVs keep hearing each other.
    #[arg(long, requires = "swarm_cut_at")]
    pub swarm_cut_supervisors: bool,
}

fn ms(name: &str, v: f64) -> Result<Duration> {
    if !(v.is_finite() && v >= 0.0) {
        bail!("--{name} must be a non-negative number of milliseconds, not {v}");
    }
    Ok(Duration::from_secs_f64(v / 1e3))
}

fn secs(name: &str, v: f64) -> Result<Duration> {
    if !(v.is_finite() && v >= 0.0) {
        bail!("--{name} must be a non-negative number of seconds, not {v}");
    }
    Ok(Duration::from_secs_f64(v))
}

/// Checks and converts flag values; `prefix` names the flags in errors (`swarm-` or ``).
#[allow(clippy::too_many_arguments)]
fn params_from(
    prefix: &str,
    loss: f64,
    latency_ms: f64,
    jitter_ms: f64,
    duplicate: f64,
    reorder: f64,
    cut_at: Option<f64>,
    cut_for: Option<f64>,
) -> Result<ImpairParams> {
    let p = ImpairParams {
        loss,
        latency: ms(&format!("{prefix}latency-ms"), latency_ms)?,
        jitter: ms(&format!("{prefix}jitter-ms"), jitter_ms)?,
        duplicate,
        reorder,
        reorder_delay: Duration::from_millis(50),
        cut: match (cut_at, cut_for) {
            (Some(a), Some(f)) => Some((
                secs(&format!("{prefix}cut-at"), a)?,
                secs(&format!("{prefix}cut-for"), f)?,
            )),
            _ => None,
        },
    };
    p.validate().map_err(|e| anyhow::anyhow!("--{prefix}{e}"))?;
    Ok(p)
}

impl SwarmImpairArgs {
    pub fn params(&self) -> Result<ImpairParams> {
        params_from(
            "swarm-",
            self.swarm_loss,
            self.swarm_latency_ms,
            self.swarm_jitter_ms,
            self.swarm_duplicate,
            self.swarm_reorder,
            self.swarm_cut_at,
            self.swarm_cut_for,
        )
    }
}

/// The same impairment for `laei impair`, applied in each direction.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct ImpairArgs {
    /// Drop this share of the datagrams (0..1).
    #[arg(long, default_value_t = 0.0)]
    pub loss: f64,
    /// Delay every datagram this long (ms).
    #[arg(long, default_value_t = 0.0)]
    pub latency_ms: f64,
    /// Plus or minus up to this much (ms), uniformly.
    #[arg(long, default_value_t = 0.0)]
    pub jitter_ms: f64,
    /// Deliver this share twice (0..1).
    #[arg(long, default_value_t = 0.0)]
    pub duplicate: f64,
    /// Hold this share back 50 ms so later datagrams overtake it (0..1).
    #[arg(long, default_value_t = 0.0)]
    pub reorder: f64,
    /// Cut the link at this many seconds after start …
    #[arg(long, requires = "cut_for")]
    pub cut_at: Option<f64>,
    /// … for this many seconds.
    #[arg(long, requires = "cut_at")]
    pub cut_for: Option<f64>,
}

impl ImpairArgs {
    pub fn params(&self) -> Result<ImpairParams> {
        params_from(
            "",
            self.loss,
            self.latency_ms,
            self.jitter_ms,
            self.duplicate,
            self.reorder,
            self.cut_at,
            self.cut_for,
        )
    }
}

/// The counters a relay or proxy keeps while it runs.
pub type SharedStats = Arc<Mutex<ImpairStats>>;

/// [`relay`] with nothing to impair: each datagram goes to every other peer straight from the
/// receive buffer, with no copy, random draw or queue entry per peer. At 50 UAVs a datagram has
/// 51 other peers (≈ 4 M copies in a `laei scale` run); even so one task cannot keep up there on
/// two loaded cores, and the kernel drops at its socket (the demo reports how many).
async fn pass_through(
    sock: UdpSocket,
    stats: SharedStats,
    tap: Option<tokio::sync::mpsc::UnboundedSender<(std::time::SystemTime, Vec<u8>)>>,
) {
    let mut peers: Vec<SocketAddr> = Vec::new();
    let mut st = ImpairStats::default();
    let mut buf = vec![0u8; 4096];
    loop {
        let Ok((n, from)) = sock.recv_from(&mut buf).await else {
            continue;
        };
        if let Some(t) = &tap {
            let _ = t.send((std::time::SystemTime::now(), buf[..n].to_vec()));
        }
        if !peers.contains(&from) {
            peers.push(from);
        }
        for p in peers.iter().filter(|p| **p != from) {
            st.received += 1;
            let sent = match sock.try_send_to(&buf[..n], *p) {
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    sock.send_to(&buf[..n], *p).await.is_ok()
                }
                r => r.is_ok(),
            };
            st.delivered += u64::from(sent);
        }
        publish(&stats, st);
    }
}

fn publish(stats: &SharedStats, s: ImpairStats) {
    if let Ok(mut g) = stats.lock() {
        *g = s;
    }
}

/// The MAVLink 2 system id of a datagram, if it is one.
fn sysid(d: &[u8]) -> Option<u8> {
    (d.len() > 5 && d[0] == 0xFD).then(|| d[5])
}

/// Passes each swarm datagram to every other endpoint that has spoken, through `params`. With
/// `cut_only`, the cut window drops only datagrams from or to endpoints with those system ids.
pub async fn relay(
    sock: UdpSocket,
    params: ImpairParams,
    cut_only: Option<Vec<u8>>,
    stats: SharedStats,
    tap: Option<tokio::sync::mpsc::UnboundedSender<(std::time::SystemTime, Vec<u8>)>>,
) {
    if params.is_clear() && cut_only.is_none() {
        return pass_through(sock, stats, tap).await;
    }
    let start = tokio::time::Instant::now();
    let mut peers: Vec<(SocketAddr, Option<u8>)> = Vec::new();
    let selective = cut_only.is_some();
    let core = ImpairParams {
        cut: if selective { None } else { params.cut },
        ..params
    };
    let mut imp: Impairment<(Vec<u8>, SocketAddr)> = Impairment::new(core, 2024);
    let mut cut_dropped = 0u64;
    let mut buf = vec![0u8; 4096];
    loop {
        let due = imp.next_due();
        let wake = async {
            match due {
                Some(d) => tokio::time::sleep_until(start + d).await,
                None => std::future::pending::<()>().await,
            }
        };
        tokio::select! {
            r = sock.recv_from(&mut buf) => {
                let Ok((n, from)) = r else { continue };
                if let Some(t) = &tap {
                    let _ = t.send((std::time::SystemTime::now(), buf[..n].to_vec()));
                }
                let id = sysid(&buf[..n]);
                match peers.iter_mut().find(|p| p.0 == from) {
                    Some(p) => p.1 = p.1.or(id),
                    None => peers.push((from, id)),
                }
                let now = start.elapsed();
                let in_cut = params.cut.is_some_and(|(a, l)| now >= a && now < a + l);
                let cut = |other: Option<u8>| match &cut_only {
                    Some(ids) => in_cut && [id, other].iter().flatten().any(|s| ids.contains(s)),
                    None => false,
                };
                for (p, other) in peers.iter().filter(|p| p.0 != from) {
                    if cut(*other) {
                        cut_dropped += 1;
                    } else {
                        imp.submit(now, (buf[..n].to_vec(), *p));
                    }
                }
            }
            _ = wake => {}
        }
        for (bytes, to) in imp.release(start.elapsed()) {
            let _ = sock.send_to(&bytes, to).await;
        }
        let mut st = imp.stats();
        st.cut += cut_dropped;
        st.received += cut_dropped;
        publish(&stats, st);
    }
}

#[derive(clap::Args, Debug)]
pub struct ImpairProxyArgs {
    /// Where the proxy listens (the side that starts talking sends here).
    #[arg(long)]
    pub listen: String,
    /// Where it forwards to; answers go back to whoever sent last.
    #[arg(long)]
    pub forward: String,
    #[command(flatten)]
    pub impair: ImpairArgs,
}

/// `laei impair`: a two-way UDP proxy applying the same impairment in each direction.
pub async fn proxy(a: ImpairProxyArgs) -> Result<()> {
    let params = a.impair.params()?;
    let outside = UdpSocket::bind(&a.listen)
        .await
        .with_context(|| format!("cannot listen on {}", a.listen))?;
    let inside = UdpSocket::bind("0.0.0.0:0")
        .await
        .context("bind the proxy's far side")?;
    let target: SocketAddr = tokio::net::lookup_host(&a.forward)
        .await
        .with_context(|| format!("--forward {}", a.forward))?
        .next()
        .with_context(|| format!("--forward {}: resolves to nothing", a.forward))?;
    println!(
        "READY {}",
        serde_json::json!({ "listen": outside.local_addr()?.to_string(), "forward": target.to_string() })
    );
    let start = tokio::time::Instant::now();
    let mut up: Impairment<Vec<u8>> = Impairment::new(params, 1);
    let mut down: Impairment<Vec<u8>> = Impairment::new(params, 2);
    let mut client: Option<SocketAddr> = None;
    let (mut b1, mut b2) = (vec![0u8; 65536], vec![0u8; 65536]);
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        .context("install the SIGTERM handler")?;
    loop {
        let due = [up.next_due(), down.next_due()].into_iter().flatten().min();
        let wake = async {
            match due {
                Some(d) => tokio::time::sleep_until(start + d).await,
                None => std::future::pending::<()>().await,
            }
        };
        tokio::select! {
            r = outside.recv_from(&mut b1) => {
                if let Ok((n, from)) = r {
                    client = Some(from);
                    up.submit(start.elapsed(), b1[..n].to_vec());
                }
            }
            r = inside.recv_from(&mut b2) => {
                if let Ok((n, _)) = r {
                    down.submit(start.elapsed(), b2[..n].to_vec());
                }
            }
            _ = wake => {}
            _ = tokio::signal::ctrl_c() => break,
            _ = term.recv() => break,
        }
        let now = start.elapsed();
        for b in up.release(now) {
            let _ = inside.send_to(&b, target).await;
        }
        if let Some(c) = client {
            for b in down.release(now) {
                let _ = outside.send_to(&b, c).await;
            }
        }
    }
    let (u, d) = (up.stats(), down.stats());
    println!(
        "{}",
        serde_json::json!({
            "up": { "received": u.received, "lost": u.lost, "cut": u.cut, "duplicated": u.duplicated, "delivered": u.delivered },
            "down": { "received": d.received, "lost": d.lost, "cut": d.cut, "duplicated": d.duplicated, "delivered": d.delivered },
        })
    );
    Ok(())
}
