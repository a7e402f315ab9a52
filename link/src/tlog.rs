//! `.tlog` files: each frame behind an 8-byte big-endian microsecond Unix timestamp, the format
//! QGroundControl writes and pymavlink's `mavlogdump.py` reads.

use crate::LinkError;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::time::{SystemTime, UNIX_EPOCH};

#[derive(Debug)]
pub struct TlogWriter {
    out: BufWriter<File>,
    path: String,
}

impl TlogWriter {
    pub fn create(path: &Path) -> Result<Self, LinkError> {
        let file = File::create(path).map_err(|source| LinkError::Tlog {
            path: path.display().to_string(),
            source,
        })?;
        Ok(Self {
            out: BufWriter::new(file),
            path: path.display().to_string(),
        })
    }

    /// Appends one frame stamped with the wall-clock time now.
    pub fn write_frame(&mut self, frame: &[u8]) -> Result<(), LinkError> {
        let us = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_micros() as u64)
            .unwrap_or(0);
        self.write_frame_at(us, frame)
    }

    pub fn write_frame_at(&mut self, unix_us: u64, frame: &[u8]) -> Result<(), LinkError> {
        let path = &self.path;
        self.out
            .write_all(&unix_us.to_be_bytes())
            .and_then(|()| self.out.write_all(frame))
            .map_err(|source| LinkError::Tlog {
                path: path.clone(),
                source,
            })
    }

    pub fn flush(&mut self) -> Result<(), LinkError> {
        let path = &self.path;
        self.out.flush().map_err(|source| LinkError::Tlog {
            path: path.clone(),
            source,
        })
    }
}

/// Reads a `.tlog` into (timestamp µs, frame) pairs, decoding frames with [`crate::Framer`].
pub fn read_tlog(bytes: &[u8]) -> (Vec<(u64, crate::Received)>, crate::FramerStats) {
    let mut framer = crate::Framer::new();
    let mut out = Vec::new();
    let mut i = 0;
    while i + 8 < bytes.len() {
        let mut ts = [0u8; 8];
        ts.copy_from_slice(&bytes[i..i + 8]);
        let t = u64::from_be_bytes(ts);
        i += 8;
        // The frame length is in its header; let the framer find the end.
        let len = frame_len(&bytes[i..])
            .unwrap_or(bytes.len() - i)
            .min(bytes.len() - i);
        for f in framer.push_datagram(&bytes[i..i + len]) {
            out.push((t, f));
        }
        i += len;
    }
    (out, framer.stats())
}

fn frame_len(b: &[u8]) -> Option<usize> {
    match *b.first()? {
        0xFD => {
            let len = *b.get(1)? as usize;
            let signed = b.get(2)? & 1 == 1;
            Some(10 + len + 2 + if signed { 13 } else { 0 })
        }
        0xFE => Some(6 + *b.get(1)? as usize + 2),
        _ => None,
    }
}
