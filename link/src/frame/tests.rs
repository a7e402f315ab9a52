use super::*;
use crate::tlog::read_tlog;
use mavlink::dialects::common::*;
use proptest::prelude::*;

fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

const TLOG: &[u8] = include_bytes!("../../../tests/fixtures/px4-sitl/px4-sitl-sih-offboard.tlog");

#[test]
fn encode_then_decode_round_trips() {
    let mut enc = Encoder::new(1, 191);
    let a = enc.encode(&heartbeat());
    let b = enc.encode(&heartbeat());
    assert_eq!(a[0], 0xFD, "MAVLink 2");
    let mut f = Framer::new();
    let got = f.push(&[a.clone(), b].concat());
    assert_eq!(got.len(), 2);
    assert_eq!(
        got[0].header,
        MavHeader {
            system_id: 1,
            component_id: 191,
            sequence: 0
        }
    );
    assert_eq!(got[1].header.sequence, 1);
    assert_eq!(got[0].msg, heartbeat());
    assert_eq!(got[0].raw, a);
}

/// Golden bytes: HEARTBEAT from system 1, component 191 (onboard computer), sequence 0, type 18,
/// autopilot 8, base_mode 0, custom_mode 0, state ACTIVE. Checked against pymavlink 2.4.
#[test]
fn heartbeat_golden_bytes() {
    let bytes = Encoder::new(1, 191).encode(&heartbeat());
    let expected: [u8; 21] = [
        0xFD, 0x09, 0x00, 0x00, 0x00, 0x01, 0xBF, 0x00, 0x00, 0x00, // header, msgid 0
        0x00, 0x00, 0x00, 0x00, 0x12, 0x08, 0x00, 0x04, 0x03, // payload
        0, 0, // crc, filled below from the X.25 definition
    ];
    assert_eq!(&bytes[..19], &expected[..19]);
    let crc = mavlink::calculate_crc(&bytes[1..19], 50);
    assert_eq!(&bytes[19..], &crc.to_le_bytes());
}

#[test]
fn real_px4_sitl_traffic_decodes_without_errors() {
    let (frames, stats) = read_tlog(TLOG);
    assert_eq!(stats.crc_errors, 0, "{stats:?}");
    assert_eq!(stats.garbage_bytes, 0, "{stats:?}");
    assert!(frames.len() > 10_000, "{} frames", frames.len());
    let px4 = frames.iter().filter(|(_, f)| f.header.system_id == 1);
    let first_hb = px4
        .filter_map(|(_, f)| match &f.msg {
            MavMessage::HEARTBEAT(h) => Some(h.clone()),
            _ => None,
        })
        .next()
        .expect("PX4 heartbeat");
    assert_eq!(first_hb.custom_mode, 0x0304_0000, "boots in AUTO.LOITER");
    assert_eq!(first_hb.base_mode.bits(), 0x1d);
    assert_eq!(first_hb.autopilot, MavAutopilot::MAV_AUTOPILOT_PX4);
}

/// Re-encoding what real PX4 and a real client sent gives their exact bytes back (payload
/// truncation, CRC_EXTRA and header layout all agree with the reference implementations).
#[test]
fn reencoding_real_frames_reproduces_their_bytes() {
    let (frames, _) = read_tlog(TLOG);
    let mut checked = 0;
    for (_, f) in frames
        .iter()
        .filter(|(_, f)| f.version == MavlinkVersion::V2 && f.raw[2] == 0)
        .take(3000)
    {
        let mut enc = Encoder {
            system_id: f.header.system_id as u8,
            component_id: f.header.component_id,
            sequence: f.header.sequence,
        };
        assert_eq!(enc.encode(&f.msg), f.raw, "{:?}", f.msg);
        checked += 1;
    }
    assert!(checked > 1000);
}

#[test]
fn resynchronises_after_garbage_and_counts_it() {
    let frame = Encoder::new(1, 1).encode(&heartbeat());
    let mut stream = vec![0x00, 0x11, 0x22];
    stream.extend_from_slice(&frame);
    stream.extend_from_slice(&[0xFD, 0x05, 0x00]); // a start marker that leads nowhere
    stream.extend_from_slice(&[0x42; 7]);
    stream.extend_from_slice(&frame);
    let mut f = Framer::new();
    let got = f.push(&stream);
    assert_eq!(got.len(), 2);
    assert!(f.stats().garbage_bytes >= 3, "{:?}", f.stats());
}

#[test]
fn bad_crc_is_dropped_and_the_next_frame_survives() {
    let mut enc = Encoder::new(1, 1);
    let mut bad = enc.encode(&heartbeat());
    let n = bad.len();
    bad[n - 1] ^= 0xFF;
    let good = enc.encode(&heartbeat());
    let mut f = Framer::new();
    let got = f.push(&[bad, good].concat());
    assert_eq!(got.len(), 1);
    assert_eq!(got[0].header.sequence, 1);
    assert_eq!(f.stats().crc_errors, 1);
}

#[test]
fn truncated_datagram_and_unknown_message_are_counted() {
    let frame = Encoder::new(1, 1).encode(&heartbeat());
    let mut f = Framer::new();
    assert!(f.push_datagram(&frame[..frame.len() - 3]).is_empty());
    assert_eq!(f.stats().truncated, 1);
    // A well-formed frame with a message id no dialect here knows (msgid 0xABCDE).
    let mut unknown = vec![
        0xFD, 0x01, 0x00, 0x00, 0x00, 0x01, 0x01, 0xDE, 0xBC, 0x0A, 0x00,
    ];
    unknown.extend_from_slice(&[0x00, 0x00]);
    let got = f.push_datagram(&[unknown, frame.clone()].concat());
    assert_eq!(got.len(), 1);
    assert_eq!(f.stats().unknown_messages, 1);
}

#[test]
fn split_across_stream_reads() {
    let frame = Encoder::new(7, 1).encode(&heartbeat());
    let mut f = Framer::new();
    for (i, b) in frame.iter().enumerate() {
        let got = f.push(&[*b]);
        assert_eq!(got.len(), usize::from(i == frame.len() - 1));
    }
}

proptest! {
    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..2048)) {
        let mut f = Framer::new();
        let _ = f.push(&bytes);
        let _ = f.push_datagram(&bytes);
    }

    #[test]
    fn frames_survive_surrounding_garbage(
        pre in proptest::collection::vec(0u8..0xF0, 0..300),
        mid in proptest::collection::vec(0u8..0xF0, 0..300),
        n in 1usize..5,
    ) {
        let mut enc = Encoder::new(1, 1);
        let mut stream = pre.clone();
        for _ in 0..n {
            stream.extend(enc.encode(&heartbeat()));
            stream.extend_from_slice(&mid);
        }
        let mut f = Framer::new();
        let got = f.push(&stream);
        prop_assert_eq!(got.len(), n);
        prop_assert_eq!(f.stats().garbage_bytes as usize, pre.len() + n * mid.len());
    }
}
