//! The policy as a network service (`laei policy-serve`): the edge device answers observations
//! with actions over UDP, one datagram each way, so a simulator on a host can keep the policy
//! on the board (the paper's Jetson-in-the-loop). Sans-IO: [`Server::handle`] takes a datagram
//! and returns the answer; the shell owns the socket.
//!
//! Wire format (little-endian):
//!
//! ```text
//! request  = "LPQ1" seq:u32 n:u16 obs:f64[n]                       (n = the model's obs_dim)
//! response = "LPA1" seq:u32 status:u8 raw:f32[2] force:f64[2] infer_us:u32 [message:utf8]
//! status   = 0 ok | 1 malformed request (message says why) | 2 the policy refused (message)
//! ```
//!
//! The raw observation travels as f64 and is normalised on the server, so the server computes
//! exactly what the bridge would onboard; `raw` is the network's output, `force` the action.

use crate::PolicyError;
use crate::model::Policy;
use std::time::Instant;

pub const REQUEST_MAGIC: &[u8; 4] = b"LPQ1";
pub const RESPONSE_MAGIC: &[u8; 4] = b"LPA1";
const HEADER: usize = 10;
const RESPONSE_FIXED: usize = 4 + 4 + 1 + 8 + 16 + 4;

/// Why a datagram is not a request or a response.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WireError {
    #[error("datagram of {0} bytes is too short")]
    Short(usize),
    #[error("wrong magic {0:?}")]
    Magic([u8; 4]),
    #[error("declares {declared} values but carries {carried}")]
    Length { declared: usize, carried: usize },
    #[error("status {0} is unknown")]
    Status(u8),
}

#[derive(Debug, Clone, PartialEq)]
pub struct Request {
    pub seq: u32,
    pub obs: Vec<f64>,
}

impl Request {
    pub fn encode(&self) -> Vec<u8> {
        let mut b = Vec::with_capacity(HEADER + 8 * self.obs.len());
        b.extend_from_slice(REQUEST_MAGIC);
        b.extend_from_slice(&self.seq.to_le_bytes());
        b.extend_from_slice(&(self.obs.len().min(usize::from(u16::MAX)) as u16).to_le_bytes());
        for v in self.obs.iter().take(usize::from(u16::MAX)) {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b
    }

    pub fn decode(d: &[u8]) -> Result<Self, WireError> {
        if d.len() < HEADER {
            return Err(WireError::Short(d.len()));
        }
        let magic = [d[0], d[1], d[2], d[3]];
        if &magic != REQUEST_MAGIC {
            return Err(WireError::Magic(magic));
        }
        let seq = u32::from_le_bytes([d[4], d[5], d[6], d[7]]);
        let n = usize::from(u16::from_le_bytes([d[8], d[9]]));
        let body = &d[HEADER..];
        if body.len() != 8 * n {
            return Err(WireError::Length {
                declared: n,
                carried: body.len() / 8,
            });
        }
        let obs = body
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
            .collect();
        Ok(Self { seq, obs })
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum Answer {
    Action {
        raw: [f32; 2],
        force: [f64; 2],
        infer_us: u32,
    },
    Malformed(String),
    Refused(String),
}

#[derive(Debug, Clone, PartialEq)]
pub struct Response {
    pub seq: u32,
    pub answer: Answer,
}

impl Response {
    pub fn encode(&self) -> Vec<u8> {
        let mut b = Vec::with_capacity(RESPONSE_FIXED + 64);
        b.extend_from_slice(RESPONSE_MAGIC);
        b.extend_from_slice(&self.seq.to_le_bytes());
        let (status, raw, force, us, msg) = match &self.answer {
            Answer::Action {
                raw,
                force,
                infer_us,
            } => (0u8, *raw, *force, *infer_us, ""),
            Answer::Malformed(m) => (1, [0.0; 2], [0.0; 2], 0, m.as_str()),
            Answer::Refused(m) => (2, [0.0; 2], [0.0; 2], 0, m.as_str()),
        };
        b.push(status);
        for r in raw {
            b.extend_from_slice(&r.to_le_bytes());
        }
        for f in force {
            b.extend_from_slice(&f.to_le_bytes());
        }
        b.extend_from_slice(&us.to_le_bytes());
        b.extend_from_slice(&msg.as_bytes()[..msg.len().min(512)]);
        b
    }

    pub fn decode(d: &[u8]) -> Result<Self, WireError> {
        if d.len() < RESPONSE_FIXED {
            return Err(WireError::Short(d.len()));
        }
        let magic = [d[0], d[1], d[2], d[3]];
        if &magic != RESPONSE_MAGIC {
            return Err(WireError::Magic(magic));
        }
        let u32_at = |k: usize| u32::from_le_bytes([d[k], d[k + 1], d[k + 2], d[k + 3]]);
        let f32_at = |k: usize| f32::from_le_bytes([d[k], d[k + 1], d[k + 2], d[k + 3]]);
        let f64_at = |k: usize| {
            let mut a = [0u8; 8];
            a.copy_from_slice(&d[k..k + 8]);
            f64::from_le_bytes(a)
        };
        let seq = u32_at(4);
        let msg = String::from_utf8_lossy(&d[RESPONSE_FIXED..]).into_owned();
        let answer = match d[8] {
            0 => Answer::Action {
                raw: [f32_at(9), f32_at(13)],
                force: [f64_at(17), f64_at(25)],
                infer_us: u32_at(33),
            },
            1 => Answer::Malformed(msg),
            2 => Answer::Refused(msg),
            s => return Err(WireError::Status(s)),
        };
        Ok(Self { seq, answer })
    }
}

/// Counters of a server.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ServerStats {
    pub requests: u64,
    pub answered: u64,
    pub malformed: u64,
    pub refused: u64,
}

/// The policy behind the wire format.
#[derive(Debug)]
pub struct Server {
    policy: Policy,
    stats: ServerStats,
}

impl Server {
    pub fn new(policy: Policy) -> Self {
        Self {
            policy,
            stats: ServerStats::default(),
        }
    }

    pub fn stats(&self) -> ServerStats {
        self.stats
    }

    pub fn policy(&self) -> &Policy {
        &self.policy
    }

    /// The answer to one datagram. Garbage without even a sequence number gets no answer.
    pub fn handle(&mut self, datagram: &[u8]) -> Option<Vec<u8>> {
        self.stats.requests += 1;
        let req = match Request::decode(datagram) {
            Ok(r) => r,
            Err(e) => {
                self.stats.malformed += 1;
                let seq = (datagram.len() >= 8 && &datagram[..4] == REQUEST_MAGIC).then(|| {
                    u32::from_le_bytes([datagram[4], datagram[5], datagram[6], datagram[7]])
                })?;
                return Some(
                    Response {
                        seq,
                        answer: Answer::Malformed(e.to_string()),
                    }
                    .encode(),
                );
            }
        };
        let started = Instant::now();
        let answer = match self.policy.act(&req.obs) {
            Ok(a) => {
                self.stats.answered += 1;
                Answer::Action {
                    raw: a.raw,
                    force: a.force,
                    infer_us: started.elapsed().as_micros().min(u128::from(u32::MAX)) as u32,
                }
            }
            Err(e @ PolicyError::ObservationLength { .. }) => {
                self.stats.malformed += 1;
                Answer::Malformed(e.to_string())
            }
            Err(e) => {
                self.stats.refused += 1;
                Answer::Refused(e.to_string())
            }
        };
        Some(
            Response {
                seq: req.seq,
                answer,
            }
            .encode(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_and_responses_round_trip_and_bad_bytes_are_named() {
        let r = Request {
            seq: 7,
            obs: vec![1.0, -2.5, f64::MAX],
        };
        let b = r.encode();
        assert_eq!(&b[..4], b"LPQ1");
        assert_eq!(b.len(), 10 + 24);
        assert_eq!(Request::decode(&b), Ok(r));
        assert_eq!(Request::decode(&b[..5]), Err(WireError::Short(5)));
        assert!(matches!(
            Request::decode(&b[..b.len() - 3]),
            Err(WireError::Length { declared: 3, .. })
        ));
        let mut bad = b.clone();
        bad[0] = b'X';
        assert!(matches!(Request::decode(&bad), Err(WireError::Magic(_))));
        for answer in [
            Answer::Action {
                raw: [0.25, -1.0],
                force: [0.25, -1.0],
                infer_us: 42,
            },
            Answer::Malformed("too short".into()),
            Answer::Refused("observation[3] is NaN".into()),
        ] {
            let resp = Response { seq: 9, answer };
            assert_eq!(Response::decode(&resp.encode()), Ok(resp));
        }
        let mut b = Response {
            seq: 1,
            answer: Answer::Malformed(String::new()),
        }
        .encode();
        b[8] = 9;
        assert_eq!(Response::decode(&b), Err(WireError::Status(9)));
    }
}
