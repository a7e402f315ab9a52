//! `laei fleet …`: the operator's console, a client of the mothership's admin API.

use anyhow::{Context, Result, bail};
use laei_fleet::Client;
use laei_fleet::answers::{
    Answers, COMMAND_WAIT_S, Guidance, addressed, command_answers, guidance_answers, guided_uavs,
    launch_answers,
};
use laei_fleet::go_column;
use laei_mothership::status::FleetStatus;
use std::path::PathBuf;
use std::time::Duration;

#[derive(clap::Args, Debug)]
pub struct FleetArgs {
    /// A supervisor's admin API, IP:PORT (repeatable; default: the fleet file's [mothership]
    /// admin and backup_admin). The console asks every one and talks to the leader.
    #[arg(long, global = true, value_name = "IP:PORT")]
    pub admin: Vec<String>,
    /// The fleet file (for the admin address and token file).
    #[arg(long, global = true, default_value = "fleet.toml")]
    pub fleet: PathBuf,
    /// A file holding the bearer token (default: [mothership] admin_token_file).
    #[arg(long, global = true)]
    pub token_file: Option<PathBuf>,
    /// Print the API's JSON answer instead of a table.
    #[arg(long, global = true)]
    pub json: bool,
    #[command(subcommand)]
    pub cmd: FleetCmd,
}

#[derive(clap::Subcommand, Debug)]
pub enum FleetCmd {
    /// A table of every UAV: mode, armed, position, goal, distance, link age, guided/fallback.
    Status,
    /// The status table, refreshed; keeps running through outages and follows a failover.
    Watch {
        /// Seconds between refreshes.
        #[arg(long, default_value_t = 1.0, value_name = "S")]
        every: f64,
        /// Stop after this many refreshes (0: until Ctrl-C).
        #[arg(long, default_value_t = 0)]
        count: u32,
    },
    /// Send UAV a new goal (VMAS units).
    Assign {
        /// The UAV's id (as the fleet file names it).
        uav: u8,
        /// Goal x in the VMAS frame (VMAS units; `[transform] scale_m` metres each).
        #[arg(allow_negative_numbers = true)]
        x: f64,
        /// Goal y in the VMAS frame (VMAS units).
        #[arg(allow_negative_numbers = true)]
        y: f64,
    },
    /// Mark a UAV failed: recovery re-covers the region with the others.
    Fail {
        /// The UAV's id (as the fleet file names it).
        uav: u8,
    },
    /// Return a failed UAV that reports healthy again to the swarm, with a travel-optimal goal.
    Reinstate {
        /// The UAV's id (as the fleet file names it).
        uav: u8,
    },
    /// Set η entries for one UAV (or all with no --uav).
    Params {
        /// The UAV's id (all UAVs without it).
        #[arg(long)]
        uav: Option<u8>,
        /// α_safe: the separation kept from neighbours (VMAS units, 0.05–0.6).
        #[arg(long)]
        alpha_safe: Option<f64>,
        /// α_avoid: the weight of collision avoidance (0–5).
        #[arg(long)]
        alpha_avoid: Option<f64>,
        /// v_max: the speed limit (VMAS units per VMAS second, 0.05–1).
        #[arg(long)]
        v_max: Option<f64>,
        /// τ_comm: seconds without guidance before fallback autonomy (0.5–10).
        #[arg(long)]
        tau_comm: Option<f64>,
        /// τ_reassign: the gain a goal swap must bring (VMAS units, 0.005–0.5).
        #[arg(long)]
        tau_reassign: Option<f64>,
        /// ρ_recover: how far recovery perturbs goals (0–1).
        #[arg(long)]
        rho_recover: Option<f64>,
    },
    /// Show the goals, or set new ones (`x,y` each; assigned travel-optimally).
    Goals {
        /// `x,y` per operational UAV (VMAS units), e.g. `1.2,-1 1.2,0.5`; none: show the goals.
        #[arg(allow_negative_numbers = true, value_name = "X,Y")]
        goals: Vec<String>,
    },
    /// Launch: arm and fly the mission. Sent only to the UAVs (all by default) that report go;
    /// prints each UAV's own answer and fails unless every one launched.
    Launch {
        /// UAV ids (none: every UAV of the fleet).
        uavs: Vec<u8>,
        /// Launch past the checks an operator may override (fleet-file match, neighbours heard);
        /// PX4's pre-arm checks, the position and the rest still have to pass on the UAV.
        #[arg(long)]
        force: bool,
        /// Seconds to wait for each UAV's answer.
        #[arg(long, default_value_t = 3.0)]
        wait: f64,
    },
    /// Start or resume the mission.
    Start { uav: Option<u8> },
    /// Hold position.
    Hold { uav: Option<u8> },
    /// Land where they are.
    Land { uav: Option<u8> },
    /// Return to launch.
    Rtl { uav: Option<u8> },
}

/// An error already printed on stdout as `{"ok": false, "error": …}` (with `--json`), so a
/// script reading the JSON sees it; the process still exits 1.
#[derive(Debug, thiserror::Error)]
#[error("reported as JSON")]
pub struct ReportedAsJson;

pub async fn run(a: FleetArgs) -> Result<()> {
    let json = a.json;
    match run_inner(a).await {
        Err(e) if json => {
            println!(
                "{}",
                serde_json::json!({ "ok": false, "error": format!("{e:#}") })
            );
            Err(ReportedAsJson.into())
        }
        r => r,
    }
}

/// Runs one `laei fleet` subcommand: the status views ask every supervisor, every other request
/// goes to the leader (a standby refuses them).
async fn run_inner(a: FleetArgs) -> Result<()> {
    let clients = connect(&a)?;
    let json = a.json;
    match &a.cmd {
        FleetCmd::Status => status(&clients, json).await,
        FleetCmd::Watch { every, count } => watch(&clients, *every, *count, json).await,
        FleetCmd::Assign { uav, x, y } => {
            assign(find_leader(&clients).await?, *uav, *x, *y, json).await
        }
        FleetCmd::Fail { uav } => {
            let c = find_leader(&clients).await?;
            let answer = c
                .call("POST", "/fail", Some(serde_json::json!({"uav": uav})))
                .await?;
            print_answer(&answer, json)
        }
        FleetCmd::Reinstate { uav } => reinstate(find_leader(&clients).await?, *uav, json).await,
        FleetCmd::Params {
            uav,
            alpha_safe,
            alpha_avoid,
            v_max,
            tau_comm,
            tau_reassign,
            rho_recover,
        } => {
            let c = find_leader(&clients).await?;
            let eta = eta_entries([
                ("alpha_safe", alpha_safe),
                ("alpha_avoid", alpha_avoid),
                ("v_max", v_max),
                ("tau_comm", tau_comm),
                ("tau_reassign", tau_reassign),
                ("rho_recover", rho_recover),
            ]);
            set_params(c, *uav, eta, json).await
        }
        FleetCmd::Goals { goals } if goals.is_empty() => {
            let answer = find_leader(&clients)
                .await?
                .call("GET", "/goals", None)
                .await?;
            print_answer(&answer, json)
        }
        FleetCmd::Goals { goals } => set_goals(find_leader(&clients).await?, goals, json).await,
        FleetCmd::Launch { uavs, force, wait } => {
            launch(find_leader(&clients).await?, uavs, *force, *wait, json).await
        }
        FleetCmd::Start { uav } => {
            mission_command(find_leader(&clients).await?, "start", *uav, json).await
        }
        FleetCmd::Hold { uav } => {
            mission_command(find_leader(&clients).await?, "hold", *uav, json).await
        }
        FleetCmd::Land { uav } => {
            mission_command(find_leader(&clients).await?, "land", *uav, json).await
        }
        FleetCmd::Rtl { uav } => {
            mission_command(find_leader(&clients).await?, "rtl", *uav, json).await
        }
    }
}

/// The leader's client: every supervisor asked, the active one with the highest term (an
/// error naming each supervisor's answer when none leads).
async fn find_leader(clients: &[Client]) -> Result<&Client> {
    SwarmView::gather(clients).await.leader_client(clients)
}

/// One client per supervisor: the addresses and token from the flags, else the fleet file,
/// else the default ports on localhost.
fn connect(a: &FleetArgs) -> Result<Vec<Client>> {
    let fleet = laei_config::Fleet::load(&a.fleet).ok();
    let addrs: Vec<String> = if !a.admin.is_empty() {
        a.admin.clone()
    } else if let Some(f) = &fleet {
        vec![
            f.mothership.admin.clone(),
            f.mothership.backup_admin.clone(),
        ]
    } else {
        vec!["127.0.0.1:8750".into(), "127.0.0.1:8751".into()]
    };
    let token = match (&a.token_file, &fleet) {
        (Some(p), _) => Some(
            std::fs::read_to_string(p)
                .with_context(|| format!("read the token file {}", p.display()))?
                .trim()
                .to_string(),
        ),
        (None, Some(f)) => f.admin_token(&a.fleet)?,
        (None, None) => None,
    };
    Ok(addrs
        .into_iter()
        .map(|addr| Client::new(addr, token.clone()))
        .collect())
}

/// Prints a plain answer: its JSON, `ok (term …, epoch …)`, or the answer pretty-printed.
fn print_answer(answer: &serde_json::Value, json: bool) -> Result<()> {
    if json {
        println!("{answer}");
    } else if answer.get("ok").is_some() {
        println!("ok (term {}, epoch {})", answer["term"], answer["epoch"]);
    } else {
        println!("{}", serde_json::to_string_pretty(answer)?);
    }
    Ok(())
}

/// `laei fleet status`: every supervisor asked once, the table or its JSON.
async fn status(clients: &[Client], json: bool) -> Result<()> {
    let view = SwarmView::gather(clients).await;
    let v = view.json()?;
    if !json {
        view.print()?;
        return Ok(());
    }
    print_answer(&v, json)
}

/// `laei fleet watch`: the status every `every` seconds, `count` times (0: forever).
async fn watch(clients: &[Client], every: f64, count: u32, json: bool) -> Result<()> {
    use std::io::IsTerminal;
    let terminal = std::io::stdout().is_terminal();
    let mut n = 0;
    loop {
        // An outage is a line of the view, never the end of the watch.
        let view = SwarmView::gather(clients).await;
        if json {
            println!("{}", view.json().unwrap_or_else(|e| serde_json::json!({"ok": false, "error": format!("{e:#}"), "supervisors": view.supervisors_json()})));
        } else {
            if terminal {
                print!("\x1b[2J\x1b[H");
            } else if n > 0 {
                println!();
            }
            view.print_or_outage();
        }
        n += 1;
        if count > 0 && n >= count {
            return Ok(());
        }
        tokio::time::sleep(Duration::from_secs_f64(every.max(0.1))).await;
    }
}

/// `laei fleet assign`: a new goal for one UAV, and its answer.
async fn assign(c: &Client, uav: u8, x: f64, y: f64, json: bool) -> Result<()> {
    let answer = c
        .call(
            "POST",
            "/assign",
            Some(serde_json::json!({"uav": uav, "x": x, "y": y})),
        )
        .await?;
    let report = guidance_answers(c, &answer, &[uav], Guidance::Goal).await?;
    print_answers("assign", &answer, &report, json)
}

/// `laei fleet reinstate`: the UAV back in the swarm, and every guided UAV's answer.
async fn reinstate(c: &Client, uav: u8, json: bool) -> Result<()> {
    let answer = c
        .call("POST", "/reinstate", Some(serde_json::json!({"uav": uav})))
        .await?;
    // Every UAV not failed flies a new assignment: each one's answer.
    let ids = guided_uavs(c).await?;
    let report = guidance_answers(c, &answer, &ids, Guidance::Goal).await?;
    print_answers("reinstate", &answer, &report, json)
}

/// The η entries given on the command line, by their API names.
fn eta_entries<const N: usize>(
    entries: [(&str, &Option<f64>); N],
) -> serde_json::Map<String, serde_json::Value> {
    let mut eta = serde_json::Map::new();
    for (k, v) in entries {
        if let Some(v) = v {
            eta.insert(k.into(), serde_json::json!(v));
        }
    }
    eta
}

/// `laei fleet params`: new η entries for one UAV (or all), and each addressed UAV's answer.
async fn set_params(
    c: &Client,
    uav: Option<u8>,
    eta: serde_json::Map<String, serde_json::Value>,
    json: bool,
) -> Result<()> {
    let answer = c
        .call(
            "POST",
            "/params",
            Some(serde_json::json!({"uav": uav, "eta": eta})),
        )
        .await?;
    let ids = addressed(c, uav).await?;
    let report = guidance_answers(c, &answer, &ids, Guidance::Eta).await?;
    print_answers("params", &answer, &report, json)
}

/// The `x,y` goals of `laei fleet goals`, parsed.
fn parse_goals(goals: &[String]) -> Result<Vec<[f64; 2]>> {
    let mut parsed = Vec::new();
    for g in goals {
        let (x, y) = g
            .split_once(',')
            .with_context(|| format!("goal {g:?}: expected x,y"))?;
        let x: f64 = x.trim().parse().with_context(|| format!("goal {g:?}: x"))?;
        let y: f64 = y.trim().parse().with_context(|| format!("goal {g:?}: y"))?;
        parsed.push([x, y]);
    }
    Ok(parsed)
}

/// `laei fleet goals X,Y …`: new goals for the swarm, and every guided UAV's answer.
async fn set_goals(c: &Client, goals: &[String], json: bool) -> Result<()> {
    let parsed = parse_goals(goals)?;
    let answer = c
        .call(
            "POST",
            "/goals",
            Some(serde_json::json!({ "goals": parsed })),
        )
        .await?;
    // Every operational UAV got one of the goals.
    let ids = guided_uavs(c).await?;
    let report = guidance_answers(c, &answer, &ids, Guidance::Goal).await?;
    print_answers("goals", &answer, &report, json)
}

/// `laei fleet launch`: each UAV's own answer; fails unless every one launched.
async fn launch(c: &Client, uavs: &[u8], force: bool, wait: f64, json: bool) -> Result<()> {
    let body = serde_json::json!({
        "uavs": (!uavs.is_empty()).then_some(uavs),
        "force": force,
    });
    let answer = c.call("POST", "/launch", Some(body)).await?;
    let report = launch_answers(c, &answer, wait).await?;
    if json {
        println!(
            "{}",
            serde_json::json!({ "request": answer, "uavs": report })
        );
    } else {
        for (id, line) in &report {
            println!("UAV {id}: {}", line["answer"].as_str().unwrap_or("?"));
        }
    }
    let launched = report.values().filter(|r| r["launched"] == true).count();
    if launched < report.len() {
        bail!("{launched} of {} UAVs launched", report.len());
    }
    Ok(())
}

/// `laei fleet start|hold|land|rtl`: the mission command `name`, and each UAV's answer.
async fn mission_command(c: &Client, name: &str, uav: Option<u8>, json: bool) -> Result<()> {
    let body = serde_json::json!({ "uav": uav, "command": name });
    let answer = c.call("POST", "/command", Some(body)).await?;
    let report = command_answers(c, &answer, COMMAND_WAIT_S).await?;
    print_answers(name, &answer, &report, json)
}

/// What every supervisor of the fleet says, asked at once: the console's picture of who leads.
struct SwarmView {
    /// Each address and its status, or why it did not answer.
    answers: Vec<(String, Result<serde_json::Value, String>)>,
}

impl SwarmView {
    async fn gather(clients: &[Client]) -> Self {
        let mut answers = Vec::new();
        for c in clients {
            let r = c
                .call("GET", "/status", None)
                .await
                .map_err(|e| format!("{e:#}"));
            answers.push((c.addr().to_string(), r));
        }
        Self { answers }
    }

    /// The index of the leader: the active supervisor with the highest term (two active ones
    /// briefly during a takeover; the higher term wins there too, as on the bridges).
    fn leader(&self) -> Option<usize> {
        self.answers
            .iter()
            .enumerate()
            .filter_map(|(i, (_, r))| {
                let v = r.as_ref().ok()?;
                (v["active"] == true).then(|| (v["term"].as_u64().unwrap_or(0), i))
            })
            .max()
            .map(|(_, i)| i)
    }

    fn leader_client<'a>(&self, clients: &'a [Client]) -> Result<&'a Client> {
        match self.leader() {
            Some(i) => Ok(&clients[i]),
            None => bail!("no supervisor leads: {}", self.outage()),
        }
    }

    /// Why no supervisor leads, address by address.
    fn outage(&self) -> String {
        self.answers
            .iter()
            .map(|(addr, r)| match r {
                Ok(v) => format!(
                    "{addr}: supervisor {} in standby (term {})",
                    v["supervisor_id"], v["term"]
                ),
                Err(e) if self.answers.len() == 1 => e.clone(),
                Err(e) => format!("{addr}: {e}"),
            })
            .collect::<Vec<_>>()
            .join("; ")
    }

    fn supervisors_json(&self) -> serde_json::Value {
        let leader = self.leader();
        serde_json::Value::Array(
            self.answers
                .iter()
                .enumerate()
                .map(|(i, (addr, r))| match r {
                    Ok(v) => serde_json::json!({
                        "admin": addr, "answered": true, "leads": Some(i) == leader,
                        "supervisor_id": v["supervisor_id"], "role": v["role"],
                        "active": v["active"], "term": v["term"], "epoch": v["epoch"],
                        "following": v["following"],
                    }),
                    Err(e) => serde_json::json!({ "admin": addr, "answered": false, "error": e }),
                })
                .collect(),
        )
    }

    /// The leader's status (any answering supervisor's without one) with every supervisor's
    /// line under `supervisors`.
    fn json(&self) -> Result<serde_json::Value> {
        let i = self
            .leader()
            .or_else(|| self.answers.iter().position(|(_, r)| r.is_ok()));
        let Some(Ok(v)) = i.map(|i| &self.answers[i].1) else {
            bail!("no supervisor answers: {}", self.outage());
        };
        let mut v = v.clone();
        if let Some(o) = v.as_object_mut() {
            o.insert("supervisors".into(), self.supervisors_json());
        }
        Ok(v)
    }

    /// One line per supervisor: who leads with which term, who follows, who is unreachable.
    fn print_supervisors(&self) {
        let leader = self.leader();
        for (i, (addr, r)) in self.answers.iter().enumerate() {
            match r {
                Ok(v) => println!(
                    "{} supervisor {} ({}) at {addr}: {}",
                    if Some(i) == leader { "*" } else { " " },
                    v["supervisor_id"],
                    v["role"].as_str().unwrap_or("?").to_ascii_lowercase(),
                    if Some(i) == leader {
                        format!("LEADS, term {}, epoch {}", v["term"], v["epoch"])
                    } else if v["active"] == true {
                        format!("active with a lower term {} (stepping down)", v["term"])
                    } else {
                        format!(
                            "standby, term {}, following {}",
                            v["term"],
                            v["following"]
                                .as_u64()
                                .map_or("nobody".to_string(), |f| f.to_string())
                        )
                    }
                ),
                Err(e) => println!("  {addr}: does not answer ({e})"),
            }
        }
    }

    fn print(&self) -> Result<()> {
        let v = self.json()?;
        if self.answers.len() > 1 {
            self.print_supervisors();
        }
        if self.leader().is_none() {
            println!("NO LEADER: the table is a standby's view");
        }
        print_status(&v)
    }

    /// [`SwarmView::print`], or what is wrong when nobody answers (for `watch`, which goes on).
    fn print_or_outage(&self) {
        if let Err(e) = self.print() {
            println!("{e:#}; retrying");
        }
    }
}

fn print_status(v: &serde_json::Value) -> Result<()> {
    let s: FleetStatus = serde_json::from_value(v.clone()).context("status answer")?;
    println!(
        "supervisor {} ({:?}, {}), term {}, epoch {}, failed {:?}, recoveries {}, swarm link {}",
        s.supervisor_id,
        s.role,
        if s.active { "active" } else { "standby" },
        s.term,
        s.epoch,
        s.failed,
        s.recoveries,
        if s.signed {
            format!("signed (key {})", s.key_fingerprint.unwrap_or_default())
        } else {
            "unsigned".into()
        }
    );
    for id in &s.reinstatable {
        println!(
            "UAV {id} is failed but reports healthy again: `laei fleet reinstate {id}` returns it \
             to the swarm"
        );
    }
    if s.stats.own_id_heard > 0 {
        println!(
            "ALARM: {} supervisor message(s) with this supervisor's own system id {} came from \
             another sender: someone is impersonating it, or two supervisors share an id",
            s.stats.own_id_heard, s.supervisor_id
        );
    }
    println!(
        "{:>4} {:>18} {:>12} {:>5} {:>8} {:>16} {:>16} {:>7} {:>8} {:>6}  launch",
        "uav", "phase", "px4", "armed", "mode", "position", "goal", "dist", "link_s", "batt"
    );
    let xy = |p: Option<[f64; 2]>| p.map_or("-".into(), |p| format!("({:.2}, {:.2})", p[0], p[1]));
    for u in &s.uavs {
        println!(
            "{:>4} {:>18} {:>12} {:>5} {:>8} {:>16} {:>16} {:>7} {:>8} {:>6}  {}",
            u.id,
            u.phase,
            u.px4_mode.as_deref().unwrap_or("-"),
            if u.armed { "yes" } else { "no" },
            u.mode,
            xy(u.position),
            xy(u.goal),
            u.distance.map_or("-".into(), |d| format!("{d:.2}")),
            u.link_age_s.map_or("-".into(), |d| format!("{d:.1}")),
            u.battery_pct.map_or("-".into(), |b| format!("{b}%")),
            go_column(u),
        );
        if let Some(why) = &u.yield_reason {
            println!("{:>4} yielded: {why}", "");
        }
        if let Some((text, age)) = &u.last_text
            && *age < 60.0
        {
            println!("{:>4} says ({age:.0} s ago): {text}", "");
        }
    }
    Ok(())
}

/// Prints each UAV's answer (`UAV 3: accepted`, or the JSON of the request and the answers) and
/// fails unless every addressed UAV accepted.
fn print_answers(
    what: &str,
    request: &serde_json::Value,
    report: &Answers,
    json: bool,
) -> Result<()> {
    if json {
        println!(
            "{}",
            serde_json::json!({ "request": request, "uavs": report })
        );
    } else {
        for (id, line) in report {
            println!("UAV {id}: {}", line["answer"].as_str().unwrap_or("?"));
        }
    }
    let accepted = report.values().filter(|r| r["accepted"] == true).count();
    if accepted < report.len() {
        bail!("{what}: {accepted} of {} UAVs accepted", report.len());
    }
    Ok(())
}
