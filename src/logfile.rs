//! A log file with a size cap: when the next line would take the file past the cap, `FILE` is
//! renamed to `FILE.1` (`FILE.1` to `FILE.2`, …, the oldest beyond `keep` deleted) and a new
//! `FILE` is started, so a flood of log lines costs at most `cap × (keep + 1)` bytes of disk.
//! It runs on the non-blocking writer's thread (see `init_logging`), never on a flight loop.

use std::fs::{File, OpenOptions};
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// Rotates `path` by size; see the module docs.
#[derive(Debug)]
pub struct RotatingFile {
    path: PathBuf,
    cap: u64,
    keep: u32,
    file: File,
    len: u64,
    rotations: u64,
}

impl RotatingFile {
    /// Opens (appending to) `path`; `cap` is in bytes (at least 4 KiB), `keep` the rotated files
    /// kept beside it (0 keeps none: the file is restarted).
    pub fn open(path: &Path, cap: u64, keep: u32) -> io::Result<Self> {
        let file = OpenOptions::new().create(true).append(true).open(path)?;
        let len = file.metadata()?.len();
        Ok(Self {
            path: path.to_path_buf(),
            cap: cap.max(4096),
            keep,
            file,
            len,
            rotations: 0,
        })
    }

    /// How many times the file was rotated since it was opened.
    #[cfg(test)]
    pub fn rotations(&self) -> u64 {
        self.rotations
    }

    fn numbered(&self, n: u32) -> PathBuf {
        let mut p = self.path.clone().into_os_string();
        p.push(format!(".{n}"));
        PathBuf::from(p)
    }

    fn rotate(&mut self) -> io::Result<()> {
        self.file.flush()?;
        if self.keep == 0 {
            let _ = std::fs::remove_file(&self.path);
        } else {
            let _ = std::fs::remove_file(self.numbered(self.keep));
            for n in (1..self.keep).rev() {
                let from = self.numbered(n);
                if from.exists() {
                    std::fs::rename(&from, self.numbered(n + 1))?;
                }
            }
            std::fs::rename(&self.path, self.numbered(1))?;
        }
        self.file = OpenOptions::new()
            .create(true)
            .write(true)
            .truncate(true)
            .open(&self.path)?;
        self.len = 0;
        self.rotations += 1;
        Ok(())
    }
}

impl Write for RotatingFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        // A line longer than the cap goes into a file of its own rather than being cut.
        if self.len > 0 && self.len + buf.len() as u64 > self.cap {
            self.rotate()?;
        }
        let n = self.file.write(buf)?;
        self.len += n as u64;
        Ok(n)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.file.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flood_is_held_to_the_cap_times_the_files_kept() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("bridge.log");
        let mut f = RotatingFile::open(&path, 4096, 2).expect("open");
        let line = [b'x'; 99];
        for _ in 0..1000 {
            f.write_all(&line).expect("write");
            f.write_all(b"\n").expect("write");
        }
        f.flush().expect("flush");
        assert!(f.rotations() >= 20, "{}", f.rotations());
        let size = |p: &Path| std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
        assert!(size(&path) <= 4096);
        assert!(size(&dir.path().join("bridge.log.1")) <= 4096);
        assert!(size(&dir.path().join("bridge.log.2")) > 0);
        assert!(!dir.path().join("bridge.log.3").exists());
        // Whole lines: every file starts on a line.
        let rotated = std::fs::read(dir.path().join("bridge.log.1")).expect("read");
        assert_eq!(rotated.first(), Some(&b'x'));
        assert_eq!(rotated.last(), Some(&b'\n'));
    }

    #[test]
    fn an_existing_file_counts_against_the_cap() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("m.log");
        std::fs::write(&path, vec![b'a'; 4000]).expect("seed");
        let mut f = RotatingFile::open(&path, 4096, 0).expect("open");
        f.write_all(&[b'b'; 200]).expect("write");
        assert_eq!(f.rotations(), 1);
        assert_eq!(std::fs::read(&path).expect("read"), vec![b'b'; 200]);
    }
}
