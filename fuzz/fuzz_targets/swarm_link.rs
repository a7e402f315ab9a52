//! Bytes from the swarm socket into the bridge core, as `laei bridge` handles them
//! (bridge/src/daemon.rs): `Codec::decode` at the signing clock → `Bridge::on_swarm` for every
//! accepted frame (from its system id) → `Bridge::tick`, and the answers encoded for the swarm.
//!
//! Input: a flags byte, then records `[time step in 20 ms][length u16 LE][bytes]`.
//! * bit 0: the swarm link is signed (the bridge refuses unsigned, forged and replayed frames);
//! * bit 1: an authentic sender: each record is `[system id][message selector][payload]`, which
//!   the harness parses as that message and frames (and signs, with the fleet's key) as a peer
//!   or supervisor would, so arbitrary field values get past CRC and signature checks. Such a
//!   frame must be accepted;
//! * bit 2: first fly into the mission against a scripted PX4;
//! * bit 3: keep the scripted PX4 streaming between the fuzzed datagrams.
#![no_main]

use laei_bridge::Bridge;
use laei_bridge::offboard::Output;
use laei_fuzz::{Bytes, ScriptedPx4, bridge_config, check_outputs, signing_ts, swarm_key};
use laei_proto::dialect::MavMessage;
use laei_proto::{BRIDGE_COMPONENT, Codec, SUPERVISOR_COMPONENT, ids};
use libfuzzer_sys::fuzz_target;
use mavlink_core::{MavlinkVersion, Message};
use std::collections::HashMap;
use std::time::Duration;

const LAEI: [u32; 6] = [
    ids::UAV_STATE,
    ids::GOAL_ASSIGNMENT,
    ids::ETA,
    ids::SUPERVISOR_HEARTBEAT,
    ids::ACK,
    ids::MISSION_COMMAND,
];

fuzz_target!(|data: &[u8]| {
    let mut input = Bytes::new(data);
    let flags = input.u8();
    let key = (flags & 1 != 0).then(swarm_key);
    let authentic = flags & 2 != 0;
    let mut bridge = Bridge::new(bridge_config());
    let mut px4 = ScriptedPx4::default();
    let mut now = if flags & 4 != 0 {
        px4.into_mission(&mut bridge)
    } else {
        Duration::ZERO
    };
    let scripted = flags & 8 != 0;
    let id = bridge.config().id as u8;
    let mut codec = Codec::new(id, BRIDGE_COMPONENT, key.clone());
    // The bridge's own output as its peers receive it.
    let mut peer = Codec::new(2, BRIDGE_COMPONENT, key.clone());
    let mut senders: HashMap<u8, Codec> = HashMap::new();
    while let Some((dt, bytes)) = input.record() {
        now += dt;
        let ts = signing_ts(now);
        let datagram = if authentic {
            let mut rec = Bytes::new(bytes);
            let sysid = rec.u8();
            let sel = rec.u8();
            let msgid = if sel & 0x80 == 0 {
                LAEI[usize::from(sel) % LAEI.len()]
            } else {
                u32::from(rec.u16())
            };
            let Ok(msg) = MavMessage::parse(MavlinkVersion::V2, msgid, rec.take(usize::MAX)) else {
                continue;
            };
            let comp = if sysid >= 250 {
                SUPERVISOR_COMPONENT
            } else {
                BRIDGE_COMPONENT
            };
            let sender = senders
                .entry(sysid)
                .or_insert_with(|| Codec::new(sysid, comp, key.clone()));
            sender.encode(&msg, ts)
        } else {
            bytes.to_vec()
        };
        let before = bridge.phase().clone();
        let mut out = Vec::new();
        if scripted {
            out.extend(px4.stream(&mut bridge, now));
        }
        for frame in codec.decode(&datagram, ts) {
            match frame {
                Ok(f) => {
                    let from = u8::try_from(f.header.system_id).unwrap_or(0);
                    out.extend(bridge.on_swarm(now, from, &f.msg));
                }
                Err(e) => assert!(!authentic, "an authentic frame was refused: {e}"),
            }
        }
        out.extend(bridge.tick(now));
        if scripted {
            let answers = px4.answer(&mut bridge, now, &out);
            out.extend(answers);
        }
        check_outputs(&before, &out);
        for o in &out {
            if let Output::Swarm(s) = o {
                // What the bridge sends, its peers accept.
                let bytes = codec.encode(s, ts);
                let got = peer.decode(&bytes, ts);
                assert!(
                    matches!(got.as_slice(), [Ok(_)]),
                    "peers refuse the bridge's {s:?}: {got:?}"
                );
            }
        }
    }
});
