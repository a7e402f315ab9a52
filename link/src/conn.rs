//! MAVLink connection strings, in the form MAVSDK and mavlink-router users know.

use crate::LinkError;
use std::fmt;

/// Where a link goes.
///
/// * `udpin:HOST:PORT` — bind `HOST:PORT` and answer whoever sends (PX4 SITL's onboard link sends
///   to 14540, so a companion listens with `udpin:0.0.0.0:14540`).
/// * `udpout:HOST:PORT` — send to `HOST:PORT` from an ephemeral port.
/// * `tcpin:HOST:PORT` — listen and serve one client at a time.
/// * `tcpout:HOST:PORT` — connect, reconnecting when the peer goes away.
/// * `serial:PATH:BAUD` — a serial device, e.g. `serial:/dev/ttyTHS1:921600`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ConnectionSpec {
    UdpIn(String),
    UdpOut(String),
    TcpIn(String),
    TcpOut(String),
    Serial { path: String, baud: u32 },
}

impl ConnectionSpec {
    pub fn parse(spec: &str) -> Result<Self, LinkError> {
        let bad = |why: &str| LinkError::BadSpec {
            spec: spec.to_string(),
            why: why.to_string(),
        };
        let (scheme, rest) = spec
            .split_once(':')
            .ok_or_else(|| bad("expected SCHEME:ADDRESS, e.g. udpin:0.0.0.0:14540"))?;
        let host_port = |rest: &str| -> Result<String, LinkError> {
            let (host, port) = rest
                .rsplit_once(':')
                .ok_or_else(|| bad("expected HOST:PORT after the scheme"))?;
            if host.is_empty() {
                return Err(bad("empty host"));
            }
            port.parse::<u16>()
                .map_err(|_| bad("port must be a number 0-65535"))?;
            Ok(rest.to_string())
        };
        match scheme {
            "udpin" | "udp" => Ok(Self::UdpIn(host_port(rest)?)),
            "udpout" => Ok(Self::UdpOut(host_port(rest)?)),
            "tcpin" => Ok(Self::TcpIn(host_port(rest)?)),
            "tcpout" | "tcp" => Ok(Self::TcpOut(host_port(rest)?)),
            "serial" => {
                let (path, baud) = rest
                    .rsplit_once(':')
                    .ok_or_else(|| bad("expected serial:PATH:BAUD"))?;
                if path.is_empty() {
                    return Err(bad("empty serial device path"));
                }
                let baud = baud
                    .parse::<u32>()
                    .ok()
                    .filter(|b| *b > 0)
                    .ok_or_else(|| bad("baud must be a positive number"))?;
                Ok(Self::Serial {
                    path: path.to_string(),
                    baud,
                })
            }
            _ => Err(bad(
                "unknown scheme; use udpin, udpout, tcpin, tcpout or serial",
            )),
        }
    }

    /// The UDP or TCP port, if this spec has one (serial links have none).
    pub fn port(&self) -> Option<u16> {
        match self {
            Self::UdpIn(a) | Self::UdpOut(a) | Self::TcpIn(a) | Self::TcpOut(a) => {
                a.rsplit_once(':').and_then(|(_, p)| p.parse().ok())
            }
            Self::Serial { .. } => None,
        }
    }
}

impl fmt::Display for ConnectionSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::UdpIn(a) => write!(f, "udpin:{a}"),
            Self::UdpOut(a) => write!(f, "udpout:{a}"),
            Self::TcpIn(a) => write!(f, "tcpin:{a}"),
            Self::TcpOut(a) => write!(f, "tcpout:{a}"),
            Self::Serial { path, baud } => write!(f, "serial:{path}:{baud}"),
        }
    }
}

impl std::str::FromStr for ConnectionSpec {
    type Err = LinkError;
    fn from_str(s: &str) -> Result<Self, LinkError> {
        Self::parse(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_every_scheme_and_round_trips() {
        for s in [
            "udpin:0.0.0.0:14540",
            "udpout:127.0.0.1:14580",
            "tcpin:127.0.0.1:5760",
            "tcpout:10.0.0.2:5760",
            "serial:/dev/ttyTHS1:921600",
            "udpin:[::1]:14540",
        ] {
            let spec = ConnectionSpec::parse(s).expect(s);
            assert_eq!(spec.to_string(), s);
        }
        assert_eq!(
            ConnectionSpec::parse("udpin:0.0.0.0:14540")
                .expect("ok")
                .port(),
            Some(14540)
        );
    }

    #[test]
    fn rejects_bad_strings_with_a_reason() {
        for (s, why) in [
            ("14540", "SCHEME"),
            ("udpin:14540", "HOST:PORT"),
            ("udpin:localhost:99999", "port"),
            ("ftp:host:1", "unknown scheme"),
            ("serial:/dev/ttyS0:fast", "baud"),
            ("serial::57600", "empty"),
        ] {
            let err = ConnectionSpec::parse(s).expect_err(s).to_string();
            assert!(err.contains(why), "{s}: {err}");
        }
    }
}
