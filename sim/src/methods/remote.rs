//! The client side of `laei policy-serve` (see [`laei_policy::serve`]): one UDP request per UAV
//! per step, answered by the policy on the edge device. Latency is measured per round trip; each
//! answer is compared with local inference on the same observation.

use crate::SimError;
use laei_policy::serve::{Answer, Request, Response};
use serde::Serialize;
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

/// How long one round trip may take before the request is sent again.
pub const TIMEOUT: Duration = Duration::from_secs(2);
/// Sends before giving up on one observation.
pub const ATTEMPTS: u32 = 3;
/// Largest difference between remote and local raw actions still counted as equal (the board
/// may fuse multiply-adds differently).
pub const TOLERANCE: f32 = 1e-5;

#[derive(Debug)]
pub struct RemotePolicy {
    socket: UdpSocket,
    server: SocketAddr,
    seq: u32,
    stats: RemoteStats,
}

/// What the remote policy did over a run.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RemoteStats {
    pub server: String,
    pub requests: u64,
    pub retries: u64,
    /// Round trips (µs), in order.
    pub round_trip_us: Vec<f64>,
    /// The server's own inference time (µs), in order.
    pub infer_us: Vec<f64>,
    /// Largest |remote − local| over the raw action components.
    pub max_abs_diff: f32,
    /// Answers beyond [`TOLERANCE`] from local inference.
    pub mismatches: u64,
}

/// Median and 99th percentile (nearest rank) of `xs`.
pub fn median_p99(xs: &[f64]) -> (f64, f64) {
    if xs.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let rank = |q: f64| v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
    (rank(0.5), rank(0.99))
}

impl RemoteStats {
    pub fn merge(&mut self, o: &RemoteStats) {
        if self.server.is_empty() {
            self.server = o.server.clone();
        }
        self.requests += o.requests;
        self.retries += o.retries;
        self.round_trip_us.extend(&o.round_trip_us);
        self.infer_us.extend(&o.infer_us);
        self.max_abs_diff = self.max_abs_diff.max(o.max_abs_diff);
        self.mismatches += o.mismatches;
    }
}

fn io(what: &str, source: std::io::Error) -> SimError {
    SimError::Remote {
        what: what.to_string(),
        source: Some(source),
    }
}

impl RemotePolicy {
    pub fn connect(server: SocketAddr) -> Result<Self, SimError> {
        let bind: SocketAddr = if server.is_ipv4() {
            ([0, 0, 0, 0], 0).into()
        } else {
            (std::net::Ipv6Addr::UNSPECIFIED, 0).into()
        };
        let socket = UdpSocket::bind(bind).map_err(|e| io("bind the policy client", e))?;
        socket
            .set_read_timeout(Some(TIMEOUT))
            .map_err(|e| io("set the policy client's timeout", e))?;
        Ok(Self {
            socket,
            server,
            seq: 0,
            stats: RemoteStats {
                server: server.to_string(),
                ..RemoteStats::default()
            },
        })
    }

    pub fn stats(&self) -> &RemoteStats {
        &self.stats
    }

    /// The remote force for `obs`, checked against the local `raw` action.
    pub fn act(&mut self, obs: &[f64], local_raw: [f32; 2]) -> Result<[f64; 2], SimError> {
        self.seq = self.seq.wrapping_add(1);
        let req = Request {
            seq: self.seq,
            obs: obs.to_vec(),
        }
        .encode();
        let mut buf = [0u8; 2048];
        for attempt in 0..ATTEMPTS {
            if attempt > 0 {
                self.stats.retries += 1;
            }
            let sent = Instant::now();
            self.socket
                .send_to(&req, self.server)
                .map_err(|e| io("send an observation", e))?;
            self.stats.requests += 1;
            loop {
                let (n, from) = match self.socket.recv_from(&mut buf) {
                    Ok(x) => x,
                    Err(e)
                        if matches!(
                            e.kind(),
                            std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                        ) =>
                    {
                        break;
                    }
                    Err(e) => return Err(io("receive an action", e)),
                };
                if from != self.server {
                    continue;
                }
                let Ok(resp) = Response::decode(&buf[..n]) else {
                    continue;
                };
                if resp.seq != self.seq {
                    continue; // a late answer to an earlier attempt
                }
                let rtt = sent.elapsed().as_secs_f64() * 1e6;
                return match resp.answer {
                    Answer::Action {
                        raw,
                        force,
                        infer_us,
                    } => {
                        self.stats.round_trip_us.push(rtt);
                        self.stats.infer_us.push(f64::from(infer_us));
                        let diff = (raw[0] - local_raw[0])
                            .abs()
                            .max((raw[1] - local_raw[1]).abs());
                        self.stats.max_abs_diff = self.stats.max_abs_diff.max(diff);
                        if diff > TOLERANCE || !diff.is_finite() {
                            self.stats.mismatches += 1;
                        }
                        Ok(force)
                    }
                    Answer::Malformed(m) | Answer::Refused(m) => Err(SimError::Remote {
                        what: format!("the policy server refused an observation: {m}"),
                        source: None,
                    }),
                };
            }
        }
        Err(SimError::Remote {
            what: format!(
                "no answer from the policy server {} after {ATTEMPTS} tries of {:.0?}",
                self.server, TIMEOUT
            ),
            source: None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_by_nearest_rank() {
        let xs: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(median_p99(&xs), (50.0, 99.0));
        assert_eq!(median_p99(&[3.0]), (3.0, 3.0));
        assert!(median_p99(&[]).0.is_nan());
    }
}
