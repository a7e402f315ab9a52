//! The swarm link's shared secret: 32 bytes, stored as 64 hex digits in the file `fleet.toml`
//! names (`[swarm] key_file`). The key is never printed: its `Debug` shows only a fingerprint.

use crate::ProtoError;
use std::path::Path;

/// A MAVLink 2 signing key.
#[derive(Clone, PartialEq, Eq)]
pub struct SigningKey([u8; 32]);

impl std::fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "SigningKey(fingerprint {})", self.fingerprint())
    }
}

impl SigningKey {
    pub fn from_bytes(bytes: [u8; 32]) -> Self {
        Self(bytes)
    }

    pub(crate) fn bytes(&self) -> &[u8; 32] {
        &self.0
    }

    /// Parses 64 hex digits (surrounding whitespace allowed).
    pub fn from_hex(text: &str) -> Result<Self, ProtoError> {
        let t = text.trim();
        if t.len() != 64 {
            return Err(ProtoError::BadKey(format!(
                "expected 64 hex digits (32 bytes), found {} characters",
                t.len()
            )));
        }
        let mut out = [0u8; 32];
        for (i, chunk) in t.as_bytes().chunks(2).enumerate() {
            let hex =
                std::str::from_utf8(chunk).map_err(|_| ProtoError::BadKey("not hex".into()))?;
            out[i] = u8::from_str_radix(hex, 16).map_err(|_| {
                ProtoError::BadKey(format!("not a hex digit pair at offset {}", 2 * i))
            })?;
        }
        Ok(Self(out))
    }

    /// Reads a key file. On Unix a file that group or others may read is refused: the key is
    /// the whole of the swarm link's authentication.
    pub fn load(path: &Path) -> Result<Self, ProtoError> {
        let io = |source| ProtoError::KeyFile {
            path: path.display().to_string(),
            source,
        };
        let text = std::fs::read_to_string(path).map_err(io)?;
        let key = Self::from_hex(&text).map_err(|e| match e {
            ProtoError::BadKey(why) => ProtoError::BadKey(format!("{}: {why}", path.display())),
            other => other,
        })?;
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(path).map_err(io)?.permissions().mode() & 0o777;
            if mode & 0o077 != 0 {
                return Err(ProtoError::KeyPermissions {
                    path: path.display().to_string(),
                    mode,
                });
            }
        }
        Ok(key)
    }

    /// A new key from the operating system's random source.
    pub fn generate() -> Self {
        use rand::RngCore;
        let mut k = [0u8; 32];
        rand::rngs::OsRng.fill_bytes(&mut k);
        Self(k)
    }

    /// Writes a new key to `path` (64 hex digits, mode 0600 on Unix); an existing file is not
    /// overwritten.
    pub fn write_new(path: &Path) -> Result<Self, ProtoError> {
        let io = |source| ProtoError::KeyWrite {
            path: path.display().to_string(),
            source,
        };
        let key = Self::generate();
        let mut open = std::fs::OpenOptions::new();
        open.write(true).create_new(true);
        #[cfg(unix)]
        {
            use std::os::unix::fs::OpenOptionsExt;
            open.mode(0o600);
        }
        let mut f = open.open(path).map_err(io)?;
        std::io::Write::write_all(&mut f, format!("{}\n", key.to_hex()).as_bytes()).map_err(io)?;
        Ok(key)
    }

    /// The key of a fleet file's `[swarm] key_file` ([`laei_config::Fleet::swarm_key_path`]),
    /// if it names one, logged by its fingerprint.
    pub fn load_swarm_key(path: Option<&Path>) -> Result<Option<Self>, ProtoError> {
        let Some(path) = path else {
            tracing::warn!("swarm link unsigned ([swarm] allow_unsigned = true): for a lab only");
            return Ok(None);
        };
        let key = Self::load(path)?;
        tracing::info!(
            "swarm key {} (fingerprint {})",
            path.display(),
            key.fingerprint()
        );
        Ok(Some(key))
    }

    /// The key as 64 hex digits (for writing a new key file).
    pub fn to_hex(&self) -> String {
        self.0.iter().map(|b| format!("{b:02x}")).collect()
    }

    /// A short, non-secret identifier: the first 4 bytes of a SHA-256 over the key, the way
    /// operators compare keys without showing them.
    pub fn fingerprint(&self) -> String {
        use sha2::Digest;
        let d = sha2::Sha256::digest(self.0);
        d[..4].iter().map(|b| format!("{b:02x}")).collect()
    }
}
