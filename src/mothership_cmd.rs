//! `laei mothership` (the supervisor daemon) and `laei keygen` (a swarm signing key).

use anyhow::{Context, Result};
use laei_config::Fleet;
use laei_mothership::daemon::{self, MothershipOptions};
use laei_mothership::supervisor::{Role, SupervisorConfig};
use std::path::PathBuf;

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum RoleArg {
    Primary,
    Backup,
}

#[derive(clap::Args, Debug)]
pub struct MothershipArgs {
    /// The fleet file.
    #[arg(long, default_value = "fleet.toml")]
    pub fleet: PathBuf,
    /// `primary` supervises from the start; `backup` mirrors it and takes over when it goes silent.
    #[arg(long, value_enum, default_value = "primary")]
    pub role: RoleArg,
    /// Where to receive the swarm link (UAV states, acknowledgements, the other supervisor).
    #[arg(long, default_value = "0.0.0.0:14650")]
    pub bind: String,
    /// Where to send guidance (repeatable), overriding the fleet file's [swarm] endpoints.
    #[arg(long = "endpoint")]
    pub endpoints: Vec<String>,
    /// The journal file (default: laei-ROLE.journal.json beside the fleet file).
    #[arg(long)]
    pub journal: Option<PathBuf>,
    /// Carry on from the journal an earlier run left (its term, epoch, goals and failed UAVs);
    /// with no journal there, start fresh. For a service that restarts after a crash.
    #[arg(long, conflicts_with = "fresh")]
    pub resume: bool,
    /// Start over: the fleet file's goals, no failed UAVs, epoch 0. A journal an earlier run left
    /// is moved to JOURNAL.old, not deleted.
    #[arg(long)]
    pub fresh: bool,
    /// The admin API address, overriding [mothership] admin (backup_admin for the backup); `off`
    /// disables it.
    #[arg(long)]
    pub admin: Option<String>,
    /// Write the run summary as JSON here on exit (Ctrl-C / SIGINT / SIGTERM).
    #[arg(long)]
    pub summary: Option<PathBuf>,
    /// Append every supervisor event (failure, recovery, swap, takeover, …) to this file as a
    /// JSON line when it happens (a SIGKILL loses none of them, unlike the summary).
    #[arg(long, value_name = "FILE")]
    pub events: Option<PathBuf>,
    /// Seed of the recovery's random perturbation.
    #[arg(long, default_value_t = 2024)]
    pub seed: u64,
}

/// Applies `--resume`/`--fresh` to the journal at `path` before the daemon opens it; returns what
/// is resumed (`None`: a fresh start). A journal there with neither flag is an error: a restarted
/// supervisor never picks old goals and failed UAVs up silently.
fn journal_mode(path: &std::path::Path, resume: bool, fresh: bool) -> Result<Option<String>> {
    let shown = path.display();
    let earlier = match laei_mothership::journal::Journal::new(path).load() {
        Ok(Some(snap)) => Some(format!(
            "term {}, epoch {}, failed {:?}, {} goals",
            snap.term,
            snap.epoch,
            snap.failed,
            snap.goals.len()
        )),
        Ok(None) => None,
        // Damaged: --fresh moves it away; otherwise the daemon says what is wrong with it.
        Err(e) if fresh => Some(format!("unreadable: {e}")),
        Err(e) => return Err(e).context("the journal"),
    };
    match (earlier, resume, fresh) {
        (None, true, _) => {
            eprintln!("no journal at {shown}: starting fresh");
            Ok(None)
        }
        (None, false, _) => Ok(None),
        (Some(what), true, _) => {
            eprintln!("resuming from {shown}: {what}");
            Ok(Some(what))
        }
        (Some(what), false, true) => {
            let mut old = path.as_os_str().to_owned();
            old.push(".old");
            std::fs::rename(path, &old)
                .with_context(|| format!("move the old journal {shown} aside"))?;
            eprintln!(
                "starting fresh; the earlier journal ({what}) is kept as {}",
                std::path::Path::new(&old).display()
            );
            Ok(None)
        }
        (Some(what), false, false) => anyhow::bail!(
            "{shown} holds an earlier run ({what}): pass --resume to carry on from it or --fresh \
             to start over (the old journal is kept as {shown}.old)"
        ),
    }
}

pub async fn run(a: MothershipArgs) -> Result<()> {
    let fleet = Fleet::load(&a.fleet)?;
    fleet.check_files(&a.fleet)?;
    let role = match a.role {
        RoleArg::Primary => Role::Primary,
        RoleArg::Backup => Role::Backup,
    };
    let mut config = SupervisorConfig::from_fleet(&fleet, role);
    config.seed = a.seed;
    let swarm = std::net::UdpSocket::bind(&a.bind)
        .with_context(|| format!("bind the swarm socket {}", a.bind))?;
    laei_link::transport::grow_receive_buffer(&swarm, "swarm");
    let names = if a.endpoints.is_empty() {
        fleet.swarm.endpoints.clone()
    } else {
        a.endpoints.clone()
    };
    let mut endpoints = Vec::new();
    for e in &names {
        let addr = std::net::ToSocketAddrs::to_socket_addrs(e)
            .ok()
            .and_then(|mut i| i.next())
            .with_context(|| format!("swarm endpoint {e} does not resolve"))?;
        endpoints.push(addr);
    }
    if endpoints.is_empty() {
        tracing::warn!(
            "no swarm endpoints: guidance goes nowhere (set [swarm] endpoints or --endpoint)"
        );
    }
    let key = laei_proto::SigningKey::load_swarm_key(fleet.swarm_key_path(&a.fleet)?.as_deref())
        .with_context(|| format!("[swarm] key_file in {}", a.fleet.display()))?;
    let admin_addr = a.admin.clone().unwrap_or_else(|| match role {
        Role::Primary => fleet.mothership.admin.clone(),
        Role::Backup => fleet.mothership.backup_admin.clone(),
    });
    let admin = if admin_addr == "off" {
        None
    } else {
        Some(
            std::net::TcpListener::bind(&admin_addr)
                .with_context(|| format!("bind the admin API on {admin_addr}"))?,
        )
    };
    let admin_token = fleet.admin_token(&a.fleet)?;
    let journal = a.journal.clone().unwrap_or_else(|| {
        laei_config::relative_to(
            &a.fleet,
            &format!(
                "laei-{}.journal.json",
                if role == Role::Primary {
                    "primary"
                } else {
                    "backup"
                }
            ),
        )
    });
    let resumed = journal_mode(&journal, a.resume, a.fresh)?;
    let ready = serde_json::json!({
        "swarm": swarm.local_addr()?.to_string(),
        "admin": admin.as_ref().and_then(|l| l.local_addr().ok()).map(|a| a.to_string()),
        "journal": journal.display().to_string(),
        "resumed": resumed,
    });
    println!("READY {ready}");
    let opts = MothershipOptions {
        config,
        swarm,
        endpoints,
        key,
        journal,
        admin,
        admin_token,
        events_log: a.events.clone(),
    };
    let stop = laei_link::signal::shutdown_signal();
    let summary = daemon::run(opts, stop).await?;
    tracing::info!(
        "mothership exiting: term {}, epoch {}, {} detection(s), {} recovery(ies), {} takeover(s)",
        summary.term,
        summary.epoch,
        summary.stats.detections,
        summary.stats.recoveries,
        summary.stats.takeovers
    );
    if let Some(p) = a.summary {
        std::fs::write(&p, serde_json::to_vec_pretty(&summary)?)
            .with_context(|| format!("write {}", p.display()))?;
    }
    Ok(())
}

#[derive(clap::Args, Debug)]
pub struct KeygenArgs {
    /// Where to write the key (64 hex digits, mode 0600). Name it in [swarm] key_file.
    pub out: PathBuf,
}

pub fn keygen(a: KeygenArgs) -> Result<()> {
    if a.out.exists() {
        anyhow::bail!("{} exists; not overwriting a key", a.out.display());
    }
    let key = laei_proto::SigningKey::write_new(&a.out)?;
    println!(
        "wrote {} (fingerprint {})",
        a.out.display(),
        key.fingerprint()
    );
    Ok(())
}
