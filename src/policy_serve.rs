//! `laei policy-serve`: the policy on the companion computer, answering observations with
//! actions over UDP (wire format in `laei_policy::serve`). Prints `READY {"addr": …}` once bound,
//! answers until SIGTERM or ctrl-c, then prints its counters.

use anyhow::{Context, Result};
use laei_config::Fleet;
use laei_policy::serve::Server;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct PolicyServeArgs {
    /// The fleet file whose [policy] model is served.
    #[arg(long, default_value = "fleet.toml")]
    pub fleet: PathBuf,
    /// Serve this model directory instead (policy.onnx + metadata.json).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Where to listen (port 0 picks a free one, printed on the READY line).
    #[arg(long, default_value = "127.0.0.1:8760")]
    pub bind: String,
}

pub async fn run(a: PolicyServeArgs) -> Result<()> {
    let dir = match &a.model {
        Some(d) => d.clone(),
        None => {
            let fleet = Fleet::load(&a.fleet)?;
            fleet.model_dir(&a.fleet, None)
        }
    };
    let policy = laei_policy::Policy::load_for_flight(&dir)?;
    let socket = tokio::net::UdpSocket::bind(&a.bind)
        .await
        .with_context(|| format!("cannot listen on {}", a.bind))?;
    let addr = socket.local_addr()?;
    tracing::info!(model = %dir.display(), %addr, arch = std::env::consts::ARCH, "serving the policy");
    println!(
        "READY {}",
        serde_json::json!({ "addr": addr.to_string(), "model": dir.display().to_string(), "arch": std::env::consts::ARCH })
    );
    let mut server = Server::new(policy);
    let mut buf = vec![0u8; 65536];
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        .context("install the SIGTERM handler")?;
    loop {
        tokio::select! {
            r = socket.recv_from(&mut buf) => {
                let (n, from) = match r {
                    Ok(x) => x,
                    Err(e) => {
                        // ICMP errors from a vanished client surface here; keep serving.
                        tracing::debug!(error = %e, "receive failed");
                        continue;
                    }
                };
                if let Some(reply) = server.handle(&buf[..n]) {
                    if let Err(e) = socket.send_to(&reply, from).await {
                        tracing::debug!(error = %e, %from, "reply failed");
                    }
                } else {
                    tracing::debug!(%from, bytes = n, "not a policy request; dropped");
                }
            }
            _ = tokio::signal::ctrl_c() => break,
            _ = term.recv() => break,
        }
    }
    let s = server.stats();
    println!(
        "{}",
        serde_json::json!({ "requests": s.requests, "answered": s.answered, "malformed": s.malformed, "refused": s.refused })
    );
    Ok(())
}
