//! Bytes from PX4 into the bridge core, as `laei bridge` handles them (bridge/src/daemon.rs):
//! the link's framer (`Framer::push_datagram` for UDP, `Framer::push` for TCP and serial) →
//! `Bridge::on_mavlink` at a virtual time → `Bridge::tick`, and what the core answers encoded
//! for PX4 and the swarm.
//!
//! Input: a flags byte, then records `[time step in 20 ms][length u16 LE][bytes]`.
//! * bit 0: a byte stream (TCP, serial) instead of datagrams (UDP);
//! * bit 1: first fly into the mission against a scripted PX4;
//! * bit 2: keep the scripted PX4 streaming (heartbeat, position, accepted commands) between
//!   the fuzzed bytes, so the fuzzed frames arrive while the bridge flies.
#![no_main]

use laei_bridge::Bridge;
use laei_bridge::offboard::{ONBOARD_COMPONENT, Output};
use laei_fuzz::{Bytes, ScriptedPx4, bridge_config, check_outputs, signing_ts};
use laei_link::{Encoder, Framer};
use laei_proto::{BRIDGE_COMPONENT, Codec};
use libfuzzer_sys::fuzz_target;
use std::time::Duration;

fuzz_target!(|data: &[u8]| {
    let mut input = Bytes::new(data);
    let flags = input.u8();
    let stream = flags & 1 != 0;
    let mut bridge = Bridge::new(bridge_config());
    let mut px4 = ScriptedPx4::default();
    let mut now = if flags & 2 != 0 {
        px4.into_mission(&mut bridge)
    } else {
        Duration::ZERO
    };
    let scripted = flags & 4 != 0;
    let mut framer = Framer::new();
    let mut enc = Encoder::new(bridge.config().px4_sysid, ONBOARD_COMPONENT);
    let mut codec = Codec::new(1, BRIDGE_COMPONENT, None);
    let mut echo = Framer::new();
    while let Some((dt, bytes)) = input.record() {
        now += dt;
        let before = bridge.phase().clone();
        let mut out = Vec::new();
        if scripted {
            out.extend(px4.stream(&mut bridge, now));
        }
        let frames = if stream {
            framer.push(bytes)
        } else {
            framer.push_datagram(bytes)
        };
        for f in frames {
            out.extend(bridge.on_mavlink(now, &f.header, &f.msg));
        }
        out.extend(bridge.tick(now));
        if scripted {
            let answers = px4.answer(&mut bridge, now, &out);
            out.extend(answers);
        }
        check_outputs(&before, &out);
        for o in &out {
            match o {
                Output::Mavlink(m) => {
                    // What the bridge sends PX4 is one well-formed frame.
                    let sent = echo.push_datagram(&enc.encode(m));
                    assert_eq!(sent.len(), 1, "{m:?} did not encode to one frame");
                }
                Output::Swarm(s) => {
                    let _ = codec.encode(s, signing_ts(now));
                }
                Output::Event(_) => {}
            }
        }
    }
    let _ = framer.stats();
});
