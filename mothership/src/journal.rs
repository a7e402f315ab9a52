//! The supervisor's journal: the latest [`Snapshot`] as JSON, replaced atomically (write a
//! temporary file, fsync, rename, fsync the directory) before the guidance it records is sent.

use crate::supervisor::{SNAPSHOT_FORMAT, Snapshot};
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    #[error("cannot write the journal {path}")]
    Write {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot read the journal {path}")]
    Read {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("the journal {path} is damaged or truncated ({reason}); move it away to start fresh")]
    Corrupt { path: String, reason: String },
}

/// A journal file.
#[derive(Debug, Clone)]
pub struct Journal {
    path: PathBuf,
    writes: u64,
}

impl Journal {
    pub fn new(path: &Path) -> Self {
        Self {
            path: path.to_path_buf(),
            writes: 0,
        }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn writes(&self) -> u64 {
        self.writes
    }

    /// The snapshot on disk, `None` when there is no journal yet.
    pub fn load(&self) -> Result<Option<Snapshot>, JournalError> {
        let shown = self.path.display().to_string();
        let bytes = match std::fs::read(&self.path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(source) => {
                return Err(JournalError::Read {
                    path: shown,
                    source,
                });
            }
        };
        let snap: Snapshot = serde_json::from_slice(&bytes).map_err(|e| JournalError::Corrupt {
            path: shown.clone(),
            reason: e.to_string(),
        })?;
        if snap.format != SNAPSHOT_FORMAT {
            return Err(JournalError::Corrupt {
                path: shown,
                reason: format!("format {:?}, expected {SNAPSHOT_FORMAT:?}", snap.format),
            });
        }
        Ok(Some(snap))
    }

    /// [`Journal::store`] on tokio's blocking pool: the write and its fsyncs hold up no runtime
    /// thread (the admin server and the socket keep being served), while the caller, awaiting it,
    /// still sends nothing it records before it is durable.
    pub async fn store_off_thread(&mut self, snap: Snapshot) -> Result<(), JournalError> {
        let mut j = self.clone();
        let shown = self.path.display().to_string();
        let (j, r) = tokio::task::spawn_blocking(move || {
            let r = j.store(&snap);
            (j, r)
        })
        .await
        .map_err(|e| JournalError::Write {
            path: shown,
            source: std::io::Error::other(e),
        })?;
        *self = j;
        r
    }

    /// Replaces the journal with `snap`, durably.
    pub fn store(&mut self, snap: &Snapshot) -> Result<(), JournalError> {
        let err = |source| JournalError::Write {
            path: self.path.display().to_string(),
            source,
        };
        let bytes = serde_json::to_vec_pretty(snap).map_err(|e| err(std::io::Error::other(e)))?;
        let tmp = self.path.with_extension("tmp");
        {
            let mut f = std::fs::File::create(&tmp).map_err(err)?;
            f.write_all(&bytes).map_err(err)?;
            f.sync_all().map_err(err)?;
        }
        std::fs::rename(&tmp, &self.path).map_err(err)?;
        if let Some(dir) = self.path.parent().filter(|d| !d.as_os_str().is_empty())
            && let Ok(d) = std::fs::File::open(dir)
        {
            let _ = d.sync_all();
        }
        self.writes += 1;
        Ok(())
    }
}
