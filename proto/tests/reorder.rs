//! The signed link's replay window on a network that reorders: every genuine frame passes once,
//! in any order within the window, and no copy passes twice.

use laei_proto::dialect::*;
use laei_proto::{Codec, REORDER_SLOTS, REORDER_WINDOW, Rejected, SigningKey};
use proptest::prelude::*;

const TS: u64 = 123_456_789_012;

fn key() -> SigningKey {
    SigningKey::from_bytes([7u8; 32])
}

fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// `n` frames from one sender, stamped `step` apart from `TS`.
fn frames(n: usize, step: u64) -> Vec<Vec<u8>> {
    let mut tx = Codec::new(250, 190, Some(key()));
    (0..n as u64)
        .map(|i| tx.encode(&heartbeat(), TS + i * step))
        .collect()
}

fn ok(rx: &mut Codec, f: &[u8]) -> bool {
    rx.decode(f, TS)[0].is_ok()
}

#[test]
fn a_swapped_pair_passes_and_each_copy_is_refused() {
    let f = frames(3, 2_000); // 20 ms apart
    let mut rx = Codec::new(1, 191, Some(key()));
    assert!(ok(&mut rx, &f[1]));
    assert!(ok(&mut rx, &f[0]), "a frame 20 ms late passes");
    assert!(ok(&mut rx, &f[2]));
    for copy in &f {
        assert!(matches!(
            rx.decode(copy, TS)[0],
            Err(Rejected::Replayed { .. })
        ));
    }
}

#[test]
fn a_frame_later_than_the_window_is_refused() {
    let f = frames(2, REORDER_WINDOW + 1);
    let mut rx = Codec::new(1, 191, Some(key()));
    assert!(ok(&mut rx, &f[1]));
    assert!(matches!(
        rx.decode(&f[0], TS)[0],
        Err(Rejected::Replayed { .. })
    ));
}

#[test]
fn a_window_of_zero_is_strictly_increasing() {
    let f = frames(2, 1);
    let mut rx = Codec::new(1, 191, Some(key())).with_reorder_window(0);
    assert!(ok(&mut rx, &f[1]));
    assert!(!ok(&mut rx, &f[0]));
}

#[test]
fn beyond_the_remembered_slots_older_frames_are_refused() {
    // More frames inside the window than slots: the oldest held back is refused (never accepted
    // twice, at worst dropped).
    let n = REORDER_SLOTS + 2;
    let f = frames(n, 1);
    let mut rx = Codec::new(1, 191, Some(key()));
    for frame in &f[1..] {
        assert!(ok(&mut rx, frame));
    }
    assert!(!ok(&mut rx, &f[0]));
    for frame in &f {
        assert!(!ok(&mut rx, frame));
    }
}

#[test]
fn a_restored_stream_takes_nothing_at_or_below_its_saved_stamp() {
    let f = frames(3, 1_000);
    let mut rx = Codec::new(1, 191, Some(key()));
    rx.restore_streams(&[((0, 250, 190), TS + 1_000)], TS);
    assert!(!ok(&mut rx, &f[0]));
    assert!(!ok(&mut rx, &f[1]));
    assert!(ok(&mut rx, &f[2]));
}

proptest! {
    /// Frames delayed (a jittery network), some delivered twice: the codec passes exactly what
    /// the window's definition passes, and never a frame twice.
    #[test]
    fn reordered_and_duplicated_frames_pass_as_the_window_says(
        n in 2usize..60,
        step in 1u64..2_000,
        swaps in proptest::collection::vec((0usize..60, 1usize..4), 0..40),
        dups in proptest::collection::vec(0usize..60, 0..20),
    ) {
        let f = frames(n, step);
        let mut order: Vec<usize> = (0..n).collect();
        for (at, by) in swaps {
            let a = at % n;
            let b = (a + by).min(n - 1);
            order.swap(a, b);
        }
        let mut deliveries = order.clone();
        for d in dups {
            let d = d % n;
            let at = deliveries.iter().position(|x| *x == d).unwrap_or(0);
            deliveries.insert((at + 2).min(deliveries.len()), d);
        }
        let mut rx = Codec::new(1, 191, Some(key()));
        // Brute force: a frame passes when it never passed and is less than the window older
        // than the newest that passed (fewer frames than slots here).
        let mut passed = vec![0u32; n];
        let mut newest: Option<u64> = None;
        for i in deliveries {
            let ts = TS + i as u64 * step;
            let expect = passed[i] == 0
                && newest.is_none_or(|nw| ts > nw.saturating_sub(REORDER_WINDOW));
            let got = ok(&mut rx, &f[i]);
            prop_assert_eq!(got, expect, "frame {} (ts {})", i, ts);
            if got {
                passed[i] += 1;
                newest = Some(newest.map_or(ts, |nw| nw.max(ts)));
            }
        }
        prop_assert!(passed.iter().all(|p| *p <= 1), "a copy passed twice: {passed:?}");
    }
}
