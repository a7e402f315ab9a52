//! Framing and MAVLink 2 signing for the swarm link (sans-IO: the caller passes the clock).
//!
//! One datagram carries one or more MAVLink 2 frames. [`Codec::decode`] checks, in order: start
//! marker and length, incompatibility flags (only `SIGNED` is known), CRC with the message's
//! CRC_EXTRA, the message id and payload, and — when a key is configured — the signature and its
//! timestamp. Signing follows <https://mavlink.io/en/guide/message_signing.html>: SHA-256 over
//! key ‖ frame ‖ link id ‖ timestamp, the first 48 bits; timestamps in 10 µs units since
//! 2015-01-01 UTC are unique per (link id, system, component) stream. A datagram network reorders,
//! so a stream accepts a frame older than its newest one when it is less than [`REORDER_WINDOW`]
//! (0.5 s) older and its timestamp was not seen before (the last [`REORDER_SLOTS`] timestamps are
//! remembered; below the oldest of them everything is refused), the anti-replay window of IPsec
//! (RFC 4303 §3.4.3) applied to MAVLink's timestamps. Both ends of the clock are
//! bounded by one window (default [`CLOCK_WINDOW`], 10 s: what hosts kept in agreement by GPS time
//! or chrony need, with room): a frame stamped further ahead of the local clock is refused and its
//! timestamp never adopted, and a stream first heard further behind the newest timestamp is
//! refused. Timestamps saturate at 2⁴⁸ − 1 instead of wrapping. Every refusal is counted by reason.

use crate::dialect::MavMessage;
use mavlink_core::{MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, Message};
use std::collections::HashMap;
use std::time::{Duration, SystemTime};

use crate::SigningKey;

const STX_V2: u8 = 0xFD;
const STX_V1: u8 = 0xFE;
const HEADER: usize = 10;
const CHECKSUM: usize = 2;
const SIGNATURE: usize = 13;
const IFLAG_SIGNED: u8 = 0x01;
/// The default clock window (10 µs units: 10 s): how far ahead of the local clock a timestamp may
/// be, and how far behind the newest timestamp a new stream may start.
pub const CLOCK_WINDOW: u64 = 10 * 100_000;
/// How much older than a stream's newest frame a reordered frame may be (10 µs units: 0.5 s).
pub const REORDER_WINDOW: u64 = 50_000;
/// How many recent timestamps each stream remembers to refuse a second copy inside the window.
pub const REORDER_SLOTS: usize = 64;
/// The largest timestamp the 48-bit field holds.
pub const MAX_TIMESTAMP: u64 = (1 << 48) - 1;
/// 2015-01-01T00:00:00Z as a Unix time.
const SIGNING_EPOCH_UNIX_S: u64 = 1_420_070_400;

/// The signing timestamp (10 µs units since 2015-01-01 UTC) of a wall-clock time.
pub fn signing_timestamp(unix: Duration) -> u64 {
    (unix.as_micros() as u64).saturating_sub(SIGNING_EPOCH_UNIX_S * 1_000_000) / 10
}

/// The signing timestamp of now.
pub fn signing_timestamp_now() -> u64 {
    let unix = SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .unwrap_or_default();
    signing_timestamp(unix)
}

/// Why a frame was refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Rejected {
    /// Bytes that do not start a MAVLink 2 frame.
    Garbage,
    /// A MAVLink 1 frame: the swarm link is MAVLink 2 only (signing needs it).
    Mavlink1,
    /// The datagram ended inside a frame.
    Truncated,
    /// An incompatibility flag this implementation does not know.
    UnknownFlags(u8),
    BadCrc {
        msgid: u32,
    },
    UnknownMessage {
        msgid: u32,
    },
    /// The payload did not decode (e.g. an enum value out of range).
    Malformed {
        msgid: u32,
        reason: String,
    },
    /// Signing is required and the frame is not signed.
    Unsigned {
        msgid: u32,
    },
    /// The signature does not match the key.
    BadSignature {
        msgid: u32,
    },
    /// The timestamp was seen before on its stream, or is older than the stream's reorder window
    /// (a replay, or a copy delayed beyond the window).
    Replayed {
        msgid: u32,
    },
    /// A new stream whose timestamp is too far behind.
    StaleStream {
        msgid: u32,
    },
    /// A timestamp further ahead of the local clock than the clock window: adopting it would
    /// push every node's clock forward (and, at 2⁴⁸, wrap it), so it is refused.
    FutureTimestamp {
        msgid: u32,
    },
}

impl Rejected {
    pub fn reason(&self) -> &'static str {
        match self {
            Rejected::Garbage => "garbage",
            Rejected::Mavlink1 => "mavlink1",
            Rejected::Truncated => "truncated",
            Rejected::UnknownFlags(_) => "unknown_flags",
            Rejected::BadCrc { .. } => "bad_crc",
            Rejected::UnknownMessage { .. } => "unknown_message",
            Rejected::Malformed { .. } => "malformed",
            Rejected::Unsigned { .. } => "unsigned",
            Rejected::BadSignature { .. } => "bad_signature",
            Rejected::Replayed { .. } => "replayed",
            Rejected::StaleStream { .. } => "stale_stream",
            Rejected::FutureTimestamp { .. } => "future_timestamp",
        }
    }

    /// A signing refusal (as opposed to a damaged frame).
    pub fn is_auth(&self) -> bool {
        matches!(
            self,
            Rejected::Unsigned { .. }
                | Rejected::BadSignature { .. }
                | Rejected::Replayed { .. }
                | Rejected::StaleStream { .. }
                | Rejected::FutureTimestamp { .. }
        )
    }
}

impl std::fmt::Display for Rejected {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Rejected::UnknownFlags(x) => write!(f, "unknown incompatibility flags {x:#04x}"),
            Rejected::BadCrc { msgid } => write!(f, "bad CRC (message {msgid})"),
            Rejected::UnknownMessage { msgid } => write!(f, "unknown message id {msgid}"),
            Rejected::Malformed { msgid, reason } => write!(f, "message {msgid}: {reason}"),
            Rejected::Unsigned { msgid } => {
                write!(f, "unsigned message {msgid} (signing is required)")
            }
            Rejected::BadSignature { msgid } => write!(f, "bad signature on message {msgid}"),
            Rejected::Replayed { msgid } => write!(f, "replayed message {msgid} (old timestamp)"),
            Rejected::StaleStream { msgid } => {
                write!(
                    f,
                    "message {msgid} opens a stream older than the clock window"
                )
            }
            Rejected::FutureTimestamp { msgid } => {
                write!(f, "message {msgid} is stamped ahead of the clock window")
            }
            other => f.write_str(other.reason()),
        }
    }
}

/// A frame that passed every check.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub header: MavHeader,
    pub msg: MavMessage,
    /// Carried a valid signature (checked: only a codec with a key reports `true`).
    pub signed: bool,
}

/// Counts of what [`Codec::decode`] accepted and refused.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct CodecStats {
    pub accepted: u64,
    pub sent: u64,
    /// Refusals by [`Rejected::reason`].
    pub rejected: std::collections::BTreeMap<&'static str, u64>,
}

impl CodecStats {
    pub fn rejected_total(&self) -> u64 {
        self.rejected.values().sum()
    }
    /// Refusals for signing reasons (unsigned, forged, replayed, stale).
    pub fn auth_rejected(&self) -> u64 {
        [
            "unsigned",
            "bad_signature",
            "replayed",
            "stale_stream",
            "future_timestamp",
        ]
        .iter()
        .map(|r| self.rejected.get(r).copied().unwrap_or(0))
        .sum()
    }
}

/// Encoder and decoder for one endpoint of the swarm link.
#[derive(Debug)]
pub struct Codec {
    system_id: u8,
    component_id: u8,
    sequence: u8,
    signing: Option<Signing>,
    stats: CodecStats,
}

#[derive(Debug)]
struct Signing {
    key: SigningKey,
    link_id: u8,
    last_sent: u64,
    /// Newest timestamp seen or sent (never beyond a local clock plus the window).
    newest: u64,
    /// [`CLOCK_WINDOW`] unless set.
    window: u64,
    /// [`REORDER_WINDOW`] unless set.
    reorder: u64,
    streams: HashMap<(u8, u8, u8), Stream>,
}

/// What one signed stream has accepted: its newest timestamp, the recent ones, and the floor at
/// or below which every timestamp is refused.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Stream {
    newest: u64,
    floor: u64,
    recent: std::collections::BTreeSet<u64>,
}

impl Stream {
    /// A stream opened by its first frame: later frames up to the reorder window older pass.
    fn opened(ts: u64, reorder: u64) -> Self {
        Self {
            newest: ts,
            floor: ts.saturating_sub(reorder),
            recent: [ts].into(),
        }
    }

    /// A stream restored from a state file: nothing at or below its saved timestamp passes.
    fn restored(ts: u64) -> Self {
        Self {
            newest: ts,
            floor: ts,
            recent: Default::default(),
        }
    }

    /// Whether `ts` is new to this stream; if so it is recorded.
    fn accept(&mut self, ts: u64, reorder: u64) -> bool {
        if ts <= self.floor || self.recent.contains(&ts) {
            return false;
        }
        self.recent.insert(ts);
        self.newest = self.newest.max(ts);
        self.floor = self.floor.max(self.newest.saturating_sub(reorder));
        while self.recent.len() > REORDER_SLOTS {
            if let Some(oldest) = self.recent.pop_first() {
                self.floor = self.floor.max(oldest);
            }
        }
        let floor = self.floor;
        self.recent.retain(|t| *t > floor);
        true
    }
}

impl Codec {
    /// A codec sending as `system_id`/`component_id`; with a key it signs everything it sends
    /// and refuses every frame that is not validly signed.
    pub fn new(system_id: u8, component_id: u8, key: Option<SigningKey>) -> Self {
        Self {
            system_id,
            component_id,
            sequence: 0,
            signing: key.map(|key| Signing {
                key,
                link_id: 0,
                last_sent: 0,
                newest: 0,
                window: CLOCK_WINDOW,
                reorder: REORDER_WINDOW,
                streams: HashMap::new(),
            }),
            stats: CodecStats::default(),
        }
    }

    /// The link id written into outgoing signatures (default 0).
    pub fn with_link_id(mut self, link_id: u8) -> Self {
        if let Some(s) = &mut self.signing {
            s.link_id = link_id;
        }
        self
    }

    /// The clock window (10 µs units; see [`CLOCK_WINDOW`]), at least 1.
    pub fn with_clock_window(mut self, window: u64) -> Self {
        if let Some(s) = &mut self.signing {
            s.window = window.max(1);
        }
        self
    }

    /// How much older than a stream's newest frame a reordered frame may be (10 µs units; see
    /// [`REORDER_WINDOW`]); 0 makes every stream strictly increasing.
    pub fn with_reorder_window(mut self, reorder: u64) -> Self {
        if let Some(s) = &mut self.signing {
            s.reorder = reorder;
        }
        self
    }

    /// Each signed stream's last timestamp, to keep across a restart ([`Codec::restore_streams`]).
    pub fn streams(&self) -> Vec<((u8, u8, u8), u64)> {
        let mut v: Vec<_> = self
            .signing
            .iter()
            .flat_map(|s| s.streams.iter().map(|(k, st)| (*k, st.newest)))
            .collect();
        v.sort_unstable();
        v
    }

    /// Takes back the streams' last timestamps a previous run saved, so frames captured before
    /// a restart are replays to the restarted process too. A saved timestamp is kept only when it
    /// is not ahead of `now_ts` plus the window (a damaged or forged file cannot shut streams
    /// out); the newest becomes the encoder's floor as well.
    pub fn restore_streams(&mut self, saved: &[((u8, u8, u8), u64)], now_ts: u64) {
        if let Some(s) = &mut self.signing {
            let limit = now_ts.saturating_add(s.window).min(MAX_TIMESTAMP);
            for (k, t) in saved {
                if *t <= limit {
                    let e = s.streams.entry(*k).or_insert_with(|| Stream::restored(*t));
                    if *t > e.newest {
                        *e = Stream::restored(*t);
                    }
                    s.newest = s.newest.max(*t);
                    s.last_sent = s.last_sent.max(*t);
                }
            }
        }
    }

    pub fn signing(&self) -> bool {
        self.signing.is_some()
    }

    pub fn system_id(&self) -> u8 {
        self.system_id
    }

    pub fn stats(&self) -> &CodecStats {
        &self.stats
    }

    /// One frame for `msg`, signed with timestamp ≥ `now_ts` (10 µs units, see
    /// [`signing_timestamp`]) when a key is configured.
    pub fn encode(&mut self, msg: &MavMessage, now_ts: u64) -> Vec<u8> {
        let header = MavHeader {
            system_id: u32::from(self.system_id),
            component_id: self.component_id,
            sequence: self.sequence,
        };
        self.sequence = self.sequence.wrapping_add(1);
        self.stats.sent += 1;
        let mut raw = MAVLinkV2MessageRaw::new();
        match &mut self.signing {
            None => {
                raw.serialize_message(header, msg);
            }
            Some(s) => {
                raw.serialize_message_for_signing(header, msg);
                // Saturates: a link that reached 2⁴⁸ − 1 repeats it (refused as replays) rather
                // than wrapping to 0, which would make every later frame a replay for good.
                let ts = now_ts
                    .max(s.last_sent.saturating_add(1))
                    .max(s.newest)
                    .min(MAX_TIMESTAMP);
                s.last_sent = ts;
                s.newest = s.newest.max(ts);
                let len = usize::from(raw.payload_length());
                let sig_at = HEADER + len + CHECKSUM;
                let buf = raw.as_mut_slice();
                buf[sig_at] = s.link_id;
                buf[sig_at + 1..sig_at + 7].copy_from_slice(&ts.to_le_bytes()[..6]);
                let mut value = [0u8; 6];
                raw.calculate_signature(s.key.bytes(), &mut value);
                raw.as_mut_slice()[sig_at + 7..sig_at + 13].copy_from_slice(&value);
            }
        }
        raw.raw_bytes().to_vec()
    }

    /// Every frame in `datagram`, each accepted or refused with its reason. `now_ts` is the local
    /// signing clock (see [`signing_timestamp_now`]).
    pub fn decode(&mut self, datagram: &[u8], now_ts: u64) -> Vec<Result<Frame, Rejected>> {
        let mut out = Vec::new();
        let mut at = 0;
        while at < datagram.len() {
            let (used, result) = self.decode_one(&datagram[at..], now_ts);
            match &result {
                Ok(_) => self.stats.accepted += 1,
                Err(e) => *self.stats.rejected.entry(e.reason()).or_default() += 1,
            }
            out.push(result);
            at += used.max(1);
        }
        out
    }

    fn decode_one(&mut self, bytes: &[u8], now_ts: u64) -> (usize, Result<Frame, Rejected>) {
        match bytes[0] {
            STX_V2 => {}
            STX_V1 => {
                // Skip the whole v1 frame when it is all there.
                let len = bytes.get(1).map(|l| 6 + usize::from(*l) + CHECKSUM);
                return (
                    len.filter(|l| *l <= bytes.len()).unwrap_or(bytes.len()),
                    Err(Rejected::Mavlink1),
                );
            }
            _ => {
                let skip = bytes
                    .iter()
                    .position(|b| *b == STX_V2 || *b == STX_V1)
                    .unwrap_or(bytes.len());
                return (skip, Err(Rejected::Garbage));
            }
        }
        if bytes.len() < HEADER + CHECKSUM {
            return (bytes.len(), Err(Rejected::Truncated));
        }
        let len = usize::from(bytes[1]);
        let incompat = bytes[2];
        if incompat & !IFLAG_SIGNED != 0 {
            return (1, Err(Rejected::UnknownFlags(incompat)));
        }
        let signed = incompat & IFLAG_SIGNED != 0;
        let total = HEADER + len + CHECKSUM + if signed { SIGNATURE } else { 0 };
        if bytes.len() < total {
            return (bytes.len(), Err(Rejected::Truncated));
        }
        let mut raw = MAVLinkV2MessageRaw::new();
        raw.as_mut_slice()[..total].copy_from_slice(&bytes[..total]);
        let msgid = raw.message_id();
        // An unknown id has no CRC_EXTRA: tell it apart from a damaged frame.
        let Some(extra) = crc_extra(msgid) else {
            return (total, Err(Rejected::UnknownMessage { msgid }));
        };
        if !raw.has_valid_crc_with_extra_crc(extra) {
            // A damaged frame: resynchronise after its start marker.
            return (1, Err(Rejected::BadCrc { msgid }));
        }
        if let Some(s) = &mut self.signing {
            if !signed {
                return (total, Err(Rejected::Unsigned { msgid }));
            }
            let mut value = [0u8; 6];
            raw.calculate_signature(s.key.bytes(), &mut value);
            if value != raw.signature_value() {
                return (total, Err(Rejected::BadSignature { msgid }));
            }
            let ts = raw.signature_timestamp();
            let stream = (raw.signature_link_id(), bytes[5], bytes[6]);
            s.newest = s.newest.max(now_ts.min(MAX_TIMESTAMP));
            if ts > now_ts.saturating_add(s.window) {
                return (total, Err(Rejected::FutureTimestamp { msgid }));
            }
            match s.streams.get_mut(&stream) {
                Some(st) => {
                    if !st.accept(ts, s.reorder) {
                        return (total, Err(Rejected::Replayed { msgid }));
                    }
                }
                None if ts.saturating_add(s.window) < s.newest => {
                    return (total, Err(Rejected::StaleStream { msgid }));
                }
                None => {
                    s.streams.insert(stream, Stream::opened(ts, s.reorder));
                }
            }
            s.newest = s.newest.max(ts);
        }
        let msg = match MavMessage::parse(MavlinkVersion::V2, msgid, raw.payload()) {
            Ok(m) => m,
            Err(e) => {
                return (
                    total,
                    Err(Rejected::Malformed {
                        msgid,
                        reason: e.to_string(),
                    }),
                );
            }
        };
        let header = MavHeader {
            system_id: u32::from(bytes[5]),
            component_id: bytes[6],
            sequence: bytes[4],
        };
        (
            total,
            Ok(Frame {
                header,
                msg,
                // Only a codec with a key checked the signature: without one a signed frame is
                // accepted like any other, and its signature (possibly forged) means nothing.
                signed: signed && self.signing.is_some(),
            }),
        )
    }
}

/// Signed streams' last timestamps as text, one `link system component timestamp` line each
/// (what [`Codec::streams`] returns), for a state file.
pub fn streams_to_text(streams: &[((u8, u8, u8), u64)]) -> String {
    streams
        .iter()
        .map(|((l, s, c), t)| format!("{l} {s} {c} {t}\n"))
        .collect()
}

/// Parses [`streams_to_text`]; a damaged line is skipped (a state file lost to a crash costs at
/// most the protection it gave, never the start-up).
pub fn streams_from_text(text: &str) -> Vec<((u8, u8, u8), u64)> {
    text.lines()
        .filter_map(|line| {
            let mut it = line.split_whitespace();
            let l = it.next()?.parse().ok()?;
            let s = it.next()?.parse().ok()?;
            let c = it.next()?.parse().ok()?;
            let t: u64 = it.next()?.parse().ok()?;
            (it.next().is_none() && t <= MAX_TIMESTAMP).then_some(((l, s, c), t))
        })
        .collect()
}

/// CRC_EXTRA of a message id of the dialect, `None` when the id is not in it.
pub fn crc_extra(msgid: u32) -> Option<u8> {
    MavMessage::default_message_from_id(msgid).map(|_| MavMessage::extra_crc(msgid))
}
