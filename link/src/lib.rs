//! The MAVLink link layer shared by the bridge and the mock autopilot.
//!
//! * [`conn`]: connection strings (`udpin:`, `udpout:`, `tcpin:`, `tcpout:`, `serial:`).
//! * [`frame`]: a byte-stream MAVLink 1/2 framer that resynchronises on garbage and counts what it
//!   drops, and a MAVLink 2 encoder with its own sequence numbers.
//! * [`transport`] (feature `tokio`, on by default): the tokio shell: one task per link owning the socket, serial port or TCP
//!   stream, reconnecting TCP and re-learning the UDP peer without a restart.
//! * [`px4`]: PX4's mode encoding (`custom_mode` main/sub modes) and the names of its results.
//! * [`command`] and [`monitor`]: sans-IO pieces — command retries and acknowledgement matching,
//!   and heartbeat-based link liveness — that take time as an input.
//! * [`tlog`]: QGroundControl/pymavlink `.tlog` recording.
//! * [`signal`] (feature `tokio`): Ctrl-C or SIGTERM, what the daemons stop on.
//!
//! Without the default `tokio` feature the crate is IO-free: the framer, encoder, command
//! tracker, heartbeat monitor, PX4 mode names and connection strings, with no runtime, sockets
//! or serial ports (what `laei-config` and the protocol crates build on).

pub mod command;
pub mod conn;
pub mod frame;
pub mod monitor;
pub mod px4;
#[cfg(feature = "tokio")]
pub mod signal;
pub mod tlog;
#[cfg(feature = "tokio")]
pub mod transport;

pub use conn::ConnectionSpec;
pub use frame::{Encoder, Framer, FramerStats, Received};
pub use mavlink::MavHeader;
pub use mavlink::dialects::common::MavMessage;
#[cfg(feature = "tokio")]
pub use transport::{AutopilotId, Link, LinkStats};

/// Errors of the link layer.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("bad connection string {spec:?}: {why}")]
    BadSpec { spec: String, why: String },
    #[error("could not open {spec}")]
    Open {
        spec: String,
        #[source]
        source: std::io::Error,
    },
    #[cfg(feature = "tokio")]
    #[error("could not open serial port {path} at {baud} baud")]
    Serial {
        path: String,
        baud: u32,
        #[source]
        source: tokio_serial::Error,
    },
    #[error("could not write tlog {path}")]
    Tlog {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("link task has stopped")]
    Closed,
}
