//! The operator's side of the mothership's admin API: what `laei fleet …` and the lab's harnesses
//! (which launch in the operator's place) share.
//!
//! * [`client`]: one HTTP/1.1 client of the admin API (`GET /status`, `POST /launch`, …), with
//!   the token, deadlines and the supervisor's refusals as typed errors.
//! * [`answers`]: each UAV's own answer to a request, read back from the supervisor's status
//!   (its `LAEI_ACK` for a command's sequence, an assignment's or η's term and epoch).
//! * [`launch`]: wait until every UAV reports go, launch, check that each accepted.

pub mod answers;
pub mod client;
pub mod launch;

pub use client::Client;
pub use launch::{go_column, launch_when_go};

/// Errors of the console's requests.
#[derive(Debug, thiserror::Error)]
pub enum FleetError {
    #[error(
        "the mothership is unreachable at {addr} ({source}); is `laei mothership` running, and is --admin right?"
    )]
    Unreachable {
        addr: String,
        #[source]
        source: std::io::Error,
    },
    #[error("the mothership at {addr} did not answer within {seconds} s")]
    Timeout { addr: String, seconds: u64 },
    #[error("talking to the mothership at {addr}")]
    Io {
        addr: String,
        #[source]
        source: std::io::Error,
    },
    #[error("malformed HTTP answer from the mothership at {addr}: {why}")]
    Malformed { addr: String, why: String },
    #[error(
        "the mothership refused the token (401): check --token-file / [mothership] admin_token_file"
    )]
    Unauthorized,
    #[error("the mothership refused ({code}): {message}")]
    Refused { code: u16, message: String },
    #[error("the mothership's {what} answer does not parse")]
    Parse {
        what: &'static str,
        #[source]
        source: serde_json::Error,
    },
    #[error("the mothership's answer has no term and epoch: {0}")]
    NoTerm(String),
    #[error("only {go} of {n} UAVs reported go within {seconds:.0} s: {no_go}")]
    NotGo {
        go: usize,
        n: usize,
        seconds: f64,
        no_go: String,
    },
    #[error("launch: {0}")]
    LaunchRefused(String),
}
