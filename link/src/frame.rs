//! MAVLink framing: a resynchronising stream decoder and a MAVLink 2 encoder.
//!
//! The decoder accepts MAVLink 1 and 2 frames (signed MAVLink 2 frames are accepted here; checking
//! signatures is the swarm link's job), checks each frame's CRC with the message's CRC_EXTRA, and
//! on anything it cannot use drops the bytes, counts them and carries on at the next start marker.

use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkVersion, Message};

const STX_V1: u8 = 0xFE;
const STX_V2: u8 = 0xFD;
const V1_HEADER: usize = 6; // stx + len, seq, sys, comp, msgid
const V2_HEADER: usize = 10; // stx + len, incompat, compat, seq, sys, comp, msgid[3]
const SIGNATURE_LEN: usize = 13;
const IFLAG_SIGNED: u8 = 0x01;
/// Bytes kept while waiting for the rest of a frame; more than a whole frame means garbage.
const MAX_FRAME: usize = V2_HEADER + 255 + 2 + SIGNATURE_LEN;

/// A decoded frame.
#[derive(Debug, Clone)]
pub struct Received {
    pub header: MavHeader,
    pub version: MavlinkVersion,
    pub msg: MavMessage,
    /// The frame's bytes as they arrived (for `.tlog` recording).
    pub raw: Vec<u8>,
}

/// What the decoder dropped, by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FramerStats {
    pub frames: u64,
    /// Bytes before a start marker, or start markers that led nowhere.
    pub garbage_bytes: u64,
    pub crc_errors: u64,
    /// Frames with a message id outside the dialect (skipped whole).
    pub unknown_messages: u64,
    /// Frames whose payload did not decode (e.g. an enum value out of range).
    pub parse_errors: u64,
    /// Frames cut short at the end of a datagram.
    pub truncated: u64,
}

impl FramerStats {
    /// Frames (or frame starts) that were received and not used; garbage bytes are counted apart.
    pub fn dropped(&self) -> u64 {
        self.crc_errors + self.unknown_messages + self.parse_errors + self.truncated
    }
}

/// Incremental decoder for a byte stream (serial, TCP) or a sequence of datagrams (UDP).
#[derive(Debug, Default)]
pub struct Framer {
    buf: Vec<u8>,
    stats: FramerStats,
}

enum Step {
    NeedMore,
    Skip(usize),
    Frame(usize, Option<Box<Received>>),
}

impl Framer {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn stats(&self) -> FramerStats {
        self.stats
    }

    /// Feeds stream bytes; returns the frames completed by them.
    pub fn push(&mut self, bytes: &[u8]) -> Vec<Received> {
        self.buf.extend_from_slice(bytes);
        let mut out = Vec::new();
        let mut start = 0;
        loop {
            match self.step(start) {
                Step::NeedMore => break,
                Step::Skip(n) => start += n,
                Step::Frame(n, frame) => {
                    start += n;
                    if let Some(f) = frame {
                        out.push(*f);
                    }
                }
            }
        }
        self.buf.drain(..start);
        out
    }

    /// Decodes one datagram: frames never span datagrams, so whatever is left at its end is
    /// counted as truncated and discarded.
    pub fn push_datagram(&mut self, datagram: &[u8]) -> Vec<Received> {
        let out = self.push(datagram);
        if !self.buf.is_empty() {
            self.stats.truncated += 1;
            self.buf.clear();
        }
        out
    }

    fn step(&mut self, start: usize) -> Step {
        let buf = &self.buf[start..];
        let Some(pos) = buf.iter().position(|b| *b == STX_V1 || *b == STX_V2) else {
            self.stats.garbage_bytes += buf.len() as u64;
            return if buf.is_empty() {
                Step::NeedMore
            } else {
                Step::Skip(buf.len())
            };
        };
        if pos > 0 {
            self.stats.garbage_bytes += pos as u64;
            return Step::Skip(pos);
        }
        let v2 = buf[0] == STX_V2;
        let header_len = if v2 { V2_HEADER } else { V1_HEADER };
        if buf.len() < header_len {
            return Step::NeedMore;
        }
        let payload_len = buf[1] as usize;
        let (incompat, msgid, seq, sys, comp) = if v2 {
            (
                buf[2],
                u32::from_le_bytes([buf[7], buf[8], buf[9], 0]),
                buf[4],
                buf[5],
                buf[6],
            )
        } else {
            (0, u32::from(buf[5]), buf[2], buf[3], buf[4])
        };
        if incompat & !IFLAG_SIGNED != 0 {
            // An incompatibility flag we do not understand: MAVLink says drop the frame. We cannot
            // trust its length either, so resynchronise from the next byte.
            self.stats.garbage_bytes += 1;
            return Step::Skip(1);
        }
        let sig = if incompat & IFLAG_SIGNED != 0 {
            SIGNATURE_LEN
        } else {
            0
        };
        let total = header_len + payload_len + 2 + sig;
        if buf.len() < total {
            if buf.len() >= MAX_FRAME {
                self.stats.garbage_bytes += 1;
                return Step::Skip(1);
            }
            return Step::NeedMore;
        }
        let Some(extra) = crc_extra(msgid) else {
            // Its CRC cannot be checked. A real frame of another dialect is followed by the next
            // start marker (or ends the data); anything else is garbage that happened to hold one.
            if buf.len() == total || matches!(buf[total], STX_V1 | STX_V2) {
                self.stats.unknown_messages += 1;
                return Step::Frame(total, None);
            }
            self.stats.garbage_bytes += 1;
            return Step::Skip(1);
        };
        let crc_end = header_len + payload_len;
        let crc = mavlink::calculate_crc(&buf[1..crc_end], extra);
        let got = u16::from_le_bytes([buf[crc_end], buf[crc_end + 1]]);
        if crc != got {
            self.stats.crc_errors += 1;
            return Step::Skip(1);
        }
        let version = if v2 {
            MavlinkVersion::V2
        } else {
            MavlinkVersion::V1
        };
        match MavMessage::parse(version, msgid, &buf[header_len..crc_end]) {
            Ok(msg) => {
                self.stats.frames += 1;
                let header = MavHeader {
                    system_id: u32::from(sys),
                    component_id: comp,
                    sequence: seq,
                };
                Step::Frame(
                    total,
                    Some(Box::new(Received {
                        header,
                        version,
                        msg,
                        raw: buf[..total].to_vec(),
                    })),
                )
            }
            Err(_) => {
                self.stats.parse_errors += 1;
                Step::Frame(total, None)
            }
        }
    }
}

/// CRC_EXTRA of a message in the common dialect, or `None` when the id is not in it.
pub fn crc_extra(msgid: u32) -> Option<u8> {
    // The generated dialect answers 0 for unknown ids; a known message can also have CRC_EXTRA 0,
    // so ask the dialect whether it knows the id at all.
    MavMessage::default_message_from_id(msgid).map(|_| MavMessage::extra_crc(msgid))
}

/// Encodes messages as MAVLink 2 frames from one system/component, numbering them.
#[derive(Debug, Clone)]
pub struct Encoder {
    system_id: u8,
    component_id: u8,
    sequence: u8,
}

impl Encoder {
    pub fn new(system_id: u8, component_id: u8) -> Self {
        Self {
            system_id,
            component_id,
            sequence: 0,
        }
    }

    pub fn system_id(&self) -> u8 {
        self.system_id
    }

    pub fn component_id(&self) -> u8 {
        self.component_id
    }

    /// One MAVLink 2 frame holding `msg`.
    pub fn encode(&mut self, msg: &MavMessage) -> Vec<u8> {
        let header = MavHeader {
            system_id: u32::from(self.system_id),
            component_id: self.component_id,
            sequence: self.sequence,
        };
        self.sequence = self.sequence.wrapping_add(1);
        let mut raw = mavlink::MAVLinkV2MessageRaw::new();
        raw.serialize_message(header, msg);
        raw.raw_bytes().to_vec()
    }
}

#[cfg(test)]
mod tests;
