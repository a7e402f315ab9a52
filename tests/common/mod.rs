//! What several end-to-end tests share: a child killed with the test, and the demo's readiness.
#![allow(dead_code)]

use std::path::Path;
use std::time::{Duration, Instant};

/// A child process killed (and reaped) when the test ends, however it ends.
pub struct Kill(pub std::process::Child);

impl Drop for Kill {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The demo's `OUT/ready.json` (its pid, the supervisors' admin APIs, the fleet map's address)
/// once it is written; panics with `log()` if the demo exits first or `within` passes.
pub fn demo_ready(
    out: &Path,
    demo: &mut std::process::Child,
    within: Duration,
    log: impl Fn() -> String,
) -> serde_json::Value {
    let file = out.join("ready.json");
    let t = Instant::now();
    loop {
        if let Some(v) = std::fs::read(&file)
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
        {
            return v;
        }
        if let Ok(Some(status)) = demo.try_wait() {
            panic!("the demo exited ({status}) before it was ready:\n{}", log());
        }
        assert!(
            t.elapsed() < within,
            "no {} within {within:?}:\n{}",
            file.display(),
            log()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The child's stderr, read on a thread of its own so the child never blocks on a full pipe,
/// line by line into the returned channel.
pub fn stderr_lines(child: &mut std::process::Child) -> std::sync::mpsc::Receiver<String> {
    use std::io::{BufRead, BufReader};
    let stderr = child.stderr.take().expect("the child's stderr is piped");
    let (tx, rx) = std::sync::mpsc::channel::<String>();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    rx
}
