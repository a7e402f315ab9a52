//! Reading a process's CPU time and memory from /proc (Linux): the benches, the soak and the
//! scale run all sample their children this way.

/// One /proc reading of a process.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ProcSample {
    pub cpu_s: f64,
    pub rss_kb: u64,
    pub hwm_kb: u64,
}

/// utime + stime (fields 14 and 15) of a `/proc/PID/stat` line, in clock ticks, and the parent
/// pid (field 4).
pub(crate) fn parse_stat(stat: &str) -> Option<(u64, u32)> {
    let after = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = after.split_whitespace().collect();
    let ppid = f.get(1)?.parse().ok()?;
    let ticks = f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?;
    Some((ticks, ppid))
}

/// A `kB` field of `/proc/PID/status` (0 when absent).
pub(crate) fn status_kb(status: &str, key: &str) -> u64 {
    status
        .lines()
        .find(|l| l.starts_with(key))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
}

/// Clock ticks per second of /proc's CPU times (USER_HZ, 100 on Linux).
const USER_HZ: f64 = 100.0;

pub(crate) fn proc_sample(pid: u32) -> Option<ProcSample> {
    let (ticks, _) = parse_stat(&std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?)?;
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    Some(ProcSample {
        cpu_s: ticks as f64 / USER_HZ,
        rss_kb: status_kb(&status, "VmRSS:"),
        hwm_kb: status_kb(&status, "VmHWM:"),
    })
}

/// The kernel's drop count of the IPv4 UDP socket bound to `port` (the last field of its
/// `/proc/net/udp` line): datagrams that arrived while its receive buffer was full.
pub(crate) fn udp_drops(port: u16) -> Option<u64> {
    let table = std::fs::read_to_string("/proc/net/udp").ok()?;
    udp_drops_in(&table, port)
}

/// [`udp_drops`] of a `/proc/net/udp` text.
pub(crate) fn udp_drops_in(table: &str, port: u16) -> Option<u64> {
    let want = format!(":{port:04X}");
    table.lines().skip(1).find_map(|l| {
        let f: Vec<&str> = l.split_whitespace().collect();
        (f.get(1)?.ends_with(&want)).then(|| f.last()?.parse().ok())?
    })
}

#[cfg(test)]
mod udp_tests {
    use super::udp_drops_in;

    #[test]
    fn reads_the_drops_of_the_socket_on_a_port() {
        let t = "   sl  local_address rem_address   st tx_queue rx_queue tr tm->when retrnsmt   uid  timeout inode ref pointer drops\n\
  1: 0100007F:DC1A 00000000:0000 07 00000000:0018DEC0 00:00000000 00000000  1000        0 123 2 0000000000000000 3732\n\
  2: 00000000:0044 00000000:0000 07 00000000:00000000 00:00000000 00000000     0        0 124 2 0000000000000000 0\n";
        assert_eq!(udp_drops_in(t, 56346), Some(3732));
        assert_eq!(udp_drops_in(t, 68), Some(0));
        assert_eq!(udp_drops_in(t, 1), None);
    }
}
