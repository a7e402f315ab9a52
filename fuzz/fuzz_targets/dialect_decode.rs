//! The LAEI dialect decoder (`laei_proto::Codec::decode`) on a datagram, unsigned or signed, and
//! the round trip of whatever decodes: re-encoded (and re-signed) by a sender, it decodes again
//! to the same message.
//!
//! Input: a flags byte, then the datagram.
//! * bit 0: the receiver requires signatures;
//! * bit 1: the datagram is `[message selector u16 LE][payload]`, parsed as that message of the
//!   dialect (`MavMessage::parse`) before the round trip, so payload decoding of every message
//!   is reached without CRC or signature in the way.
#![no_main]

use laei_fuzz::{SIGNING_T0, swarm_key};
use laei_proto::dialect::MavMessage;
use laei_proto::{Codec, MavHeader};
use libfuzzer_sys::fuzz_target;
use mavlink_core::{MAVLinkV2MessageRaw, MavlinkVersion, Message};

/// The message's MAVLink 2 payload bytes (trailing zeros cut, as on the wire).
fn payload(msg: &MavMessage) -> Vec<u8> {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message(MavHeader::default(), msg);
    raw.payload().to_vec()
}

fn round_trip(header: MavHeader, msg: &MavMessage, signed: bool) {
    let key = signed.then(swarm_key);
    let sysid = u8::try_from(header.system_id).unwrap_or(0);
    let mut tx = Codec::new(sysid, header.component_id, key.clone());
    let mut rx = Codec::new(0, 0, key);
    let bytes = tx.encode(msg, SIGNING_T0);
    let got = rx.decode(&bytes, SIGNING_T0);
    let [Ok(frame)] = got.as_slice() else {
        panic!("{msg:?} re-encoded does not decode: {got:?}");
    };
    assert_eq!(frame.signed, signed);
    assert_eq!(frame.header.system_id, u32::from(sysid));
    assert_eq!(frame.header.component_id, header.component_id);
    assert_eq!(frame.msg.message_id(), msg.message_id());
    // Bytes, not `==`: a NaN field is the same NaN after the trip but not equal to itself.
    assert_eq!(
        payload(&frame.msg),
        payload(msg),
        "{msg:?} changed in the round trip"
    );
}

fuzz_target!(|data: &[u8]| {
    let Some((&flags, rest)) = data.split_first() else {
        return;
    };
    let signed = flags & 1 != 0;
    if flags & 2 != 0 {
        let Some((sel, payload)) = rest.split_first_chunk::<2>() else {
            return;
        };
        let sel = u16::from_le_bytes(*sel);
        // The LAEI messages (52000..52005) half the time, any common message id otherwise.
        let msgid = if sel & 0x8000 != 0 {
            52_000 + u32::from(sel % 6)
        } else {
            u32::from(sel)
        };
        if let Ok(msg) = MavMessage::parse(MavlinkVersion::V2, msgid, payload) {
            round_trip(MavHeader::default(), &msg, signed);
        }
        return;
    }
    let mut rx = Codec::new(1, 191, signed.then(swarm_key));
    let frames = rx.decode(rest, SIGNING_T0);
    let accepted = frames.iter().filter(|f| f.is_ok()).count() as u64;
    assert_eq!(rx.stats().accepted, accepted);
    assert_eq!(
        rx.stats().rejected_total(),
        frames.len() as u64 - accepted,
        "every refusal is counted"
    );
    for f in frames.into_iter().flatten() {
        // `Frame::signed`: "carried a valid signature" — checked only by a codec with a key.
        assert_eq!(
            f.signed, signed,
            "signed: {} from a codec that signs: {signed}",
            f.signed
        );
        round_trip(f.header, &f.msg, signed);
    }
});
