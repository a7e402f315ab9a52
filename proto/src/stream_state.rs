//! The signed streams' last timestamps kept in a file across restarts, so a capture taken
//! before a restart is a replay after it too ([`Codec::streams`], [`Codec::restore_streams`]).
//! Read once at start; written at most once a second when it changed, by a writer thread, so a
//! slow disk never holds up the caller's loop. A missing or damaged file costs the protection
//! it gave, never the start-up.

use crate::codec::{streams_from_text, streams_to_text};
use crate::{Codec, signing_timestamp_now};
use std::path::PathBuf;
use std::sync::mpsc;
use std::time::{Duration, Instant};

const SAVE_EVERY: Duration = Duration::from_secs(1);

/// A codec's stream state on disk (or nowhere, without a path or a key).
#[derive(Debug)]
pub struct StreamState {
    path: Option<PathBuf>,
    writer: Option<mpsc::Sender<String>>,
    last: String,
    next: Instant,
}

impl StreamState {
    /// Restores `codec`'s streams from `path` (when it has a key and the file exists) and starts
    /// the writer.
    pub fn open(path: Option<PathBuf>, codec: &mut Codec) -> Self {
        let off = Self {
            path: None,
            writer: None,
            last: String::new(),
            next: Instant::now(),
        };
        let Some(path) = path.filter(|_| codec.signing()) else {
            return off;
        };
        match std::fs::read_to_string(&path) {
            Ok(text) => {
                let saved = streams_from_text(&text);
                codec.restore_streams(&saved, signing_timestamp_now());
                tracing::info!(
                    "swarm stream state: {} stream(s) restored from {}",
                    saved.len(),
                    path.display()
                );
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => tracing::warn!(
                "swarm stream state {}: {e}; starting without it",
                path.display()
            ),
        }
        let path_for_exit = path.clone();
        let (tx, rx) = mpsc::channel::<String>();
        let spawned = std::thread::Builder::new()
            .name("swarm-state".into())
            .spawn(move || {
                let tmp = path.with_extension("tmp");
                while let Ok(mut text) = rx.recv() {
                    // Only the newest matters.
                    while let Ok(newer) = rx.try_recv() {
                        text = newer;
                    }
                    let r = std::fs::write(&tmp, &text).and_then(|()| std::fs::rename(&tmp, &path));
                    if let Err(e) = r {
                        tracing::warn!("swarm stream state {}: {e}", path.display());
                    }
                }
            });
        match spawned {
            Ok(_) => Self {
                path: Some(path_for_exit),
                writer: Some(tx),
                ..off
            },
            Err(e) => {
                tracing::warn!("swarm stream state: no writer thread ({e})");
                off
            }
        }
    }

    /// Writes the current state now, on this thread (at exit).
    pub fn save_now(&mut self, codec: &Codec) {
        let Some(path) = &self.path else { return };
        let text = streams_to_text(&codec.streams());
        let tmp = path.with_extension("exit.tmp");
        let r = std::fs::write(&tmp, &text).and_then(|()| std::fs::rename(&tmp, path));
        if let Err(e) = r {
            tracing::warn!("swarm stream state {}: {e}", path.display());
        }
        self.last = text;
    }

    /// Hands the current state to the writer when a second has passed and it changed.
    pub fn maybe_save(&mut self, codec: &Codec) {
        let Some(w) = &self.writer else { return };
        let now = Instant::now();
        if now < self.next {
            return;
        }
        self.next = now + SAVE_EVERY;
        let text = streams_to_text(&codec.streams());
        if text != self.last {
            let _ = w.send(text.clone());
            self.last = text;
        }
    }
}
