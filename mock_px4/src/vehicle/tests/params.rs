//! The GCS link's protocols on the sans-IO vehicle: PX4's parameter protocol (list, read by name
//! and index, set, the bytewise INT32 encoding, the `_HASH_CHECK`), the mission protocol with no
//! mission, and the GCS link's own streams and STATUSTEXT gate.

use super::*;
use crate::vehicle::params::HASH_CHECK;
use crate::vehicle::{Link, ParamValue};

fn id16(name: &str) -> mavlink::types::CharArray<16> {
    let mut b = [0u8; 16];
    b[..name.len()].copy_from_slice(name.as_bytes());
    b.into()
}

fn name(id: &mavlink::types::CharArray<16>) -> String {
    id.to_str().unwrap_or("").trim_end_matches('\0').to_string()
}

fn values(out: &[MavMessage]) -> Vec<PARAM_VALUE_DATA> {
    out.iter()
        .filter_map(|m| match m {
            MavMessage::PARAM_VALUE(v) => Some(v.clone()),
            _ => None,
        })
        .collect()
}

fn read_by_name(s: &mut Sim, n: &str) -> Vec<MavMessage> {
    s.send(&MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
        param_index: -1,
        target_system: 1,
        target_component: 1,
        param_id: id16(n),
    }))
}

fn set(s: &mut Sim, n: &str, v: f32, ty: MavParamType) -> Vec<MavMessage> {
    s.send(&MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: v,
        target_system: 1,
        target_component: 1,
        param_id: id16(n),
        param_type: ty,
    }))
}

#[test]
fn param_request_list_sends_the_hash_then_every_parameter_in_order() {
    let mut s = Sim::new();
    let out = s.send(&MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 1,
    }));
    let v = values(&out);
    let n = s.v.param_table().len();
    assert!(n >= 30, "{n}");
    assert_eq!(v.len(), n + 1);
    // First the hash, as PX4's send_one() does: UINT32, index -1, the count.
    assert_eq!(name(&v[0].param_id), HASH_CHECK);
    assert_eq!(v[0].param_index, u16::MAX);
    assert_eq!(v[0].param_type, MavParamType::MAV_PARAM_TYPE_UINT32);
    assert_eq!(v[0].param_value.to_bits(), s.v.param_table().hash());
    let names: Vec<String> = v[1..].iter().map(|p| name(&p.param_id)).collect();
    let mut sorted = names.clone();
    sorted.sort();
    assert_eq!(names, sorted, "PX4 sends in name order");
    for (i, p) in v[1..].iter().enumerate() {
        assert_eq!(usize::from(p.param_index), i);
        assert_eq!(usize::from(p.param_count), n);
    }
    for required in [
        "COM_OF_LOSS_T",
        "COM_OBL_RC_ACT",
        "COM_DISARM_LAND",
        "COM_RC_LOSS_T",
        "NAV_RCL_ACT",
        "MPC_XY_VEL_MAX",
        "MPC_Z_VEL_MAX_UP",
        "MPC_Z_VEL_MAX_DN",
        "MPC_ACC_HOR",
        "MPC_TKO_SPEED",
        "MPC_TKO_RAMP_T",
        "MPC_LAND_SPEED",
        "MPC_LAND_CRWL",
        "MPC_SPOOLUP_TIME",
        "MAV_SYS_ID",
        "MAV_TYPE",
        "SYS_AUTOSTART",
    ] {
        assert!(names.iter().any(|n| n == required), "{required} missing");
    }
    // Addressed to another system: PX4 stays silent.
    let other = s.send(&MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
        target_system: 2,
        target_component: 1,
    }));
    assert!(other.is_empty());
}

#[test]
fn param_value_golden_encoding_real32_as_is_int32_bytewise() {
    let mut s = Sim::new();
    // COM_OF_LOSS_T 1.0: REAL32, the float itself (0x3f800000).
    let v = values(&read_by_name(&mut s, "COM_OF_LOSS_T"));
    assert_eq!(v.len(), 1);
    assert_eq!(v[0].param_type, MavParamType::MAV_PARAM_TYPE_REAL32);
    assert_eq!(v[0].param_value.to_bits(), 0x3f80_0000);
    // SYS_AUTOSTART 10040: INT32, the int's bits in the float field (0x00002738, a denormal),
    // as PX4's memcpy puts it; never the float 10040.0 (0x461ce000).
    let v = values(&read_by_name(&mut s, "SYS_AUTOSTART"));
    assert_eq!(v[0].param_type, MavParamType::MAV_PARAM_TYPE_INT32);
    assert_eq!(v[0].param_value.to_bits(), 0x0000_2738);
    // MAV_SYS_ID is the vehicle's system id; MAV_TYPE 2 quadrotor; NAV_RCL_ACT 2 Return.
    for (n, want) in [
        ("MAV_SYS_ID", 1),
        ("MAV_TYPE", 2),
        ("NAV_RCL_ACT", 2),
        ("COM_OBL_RC_ACT", 0),
    ] {
        let v = values(&read_by_name(&mut s, n));
        assert_eq!(v[0].param_value.to_bits() as i32, want, "{n}");
    }
    let v = Vehicle::new(7, VehicleParams::default());
    assert_eq!(
        v.param_table().get("MAV_SYS_ID"),
        Some(ParamValue::Int32(7))
    );
    // PX4 defaults.
    for (n, want) in [
        ("COM_DISARM_LAND", 2.0),
        ("COM_RC_LOSS_T", 0.5),
        ("MPC_XY_VEL_MAX", 12.0),
        ("MPC_Z_VEL_MAX_UP", 3.0),
        ("MPC_Z_VEL_MAX_DN", 1.5),
        ("MPC_ACC_HOR", 3.0),
        ("MPC_TKO_SPEED", 1.5),
        ("MPC_TKO_RAMP_T", 3.0),
        ("MPC_LAND_SPEED", 0.7),
        ("MPC_LAND_CRWL", 0.3),
        ("MPC_SPOOLUP_TIME", 1.0),
    ] {
        assert_eq!(
            v.param_table().get(n),
            Some(ParamValue::Real32(want)),
            "{n}"
        );
    }
}

#[test]
fn param_request_read_by_index_and_unknowns() {
    let mut s = Sim::new();
    let (i, _) = s.v.param_table().find("MPC_TKO_SPEED").expect("param");
    let out = s.send(&MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
        param_index: i as i16,
        target_system: 1,
        target_component: 0,
        param_id: id16(""),
    }));
    let v = values(&out);
    assert_eq!(name(&v[0].param_id), "MPC_TKO_SPEED");
    assert_eq!(usize::from(v[0].param_index), i);
    // An index past the end: "[pm] unknown param ID: N"; an unknown name: nothing.
    let out = s.send(&MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
        param_index: 999,
        target_system: 1,
        target_component: 1,
        param_id: id16(""),
    }));
    assert!(values(&out).is_empty());
    assert_eq!(texts(&out), vec!["[pm] unknown param ID: 999".to_string()]);
    assert!(read_by_name(&mut s, "NO_SUCH_PARAM").is_empty());
    // The hash by name.
    let v = values(&read_by_name(&mut s, HASH_CHECK));
    assert_eq!(v[0].param_value.to_bits(), s.v.param_table().hash());
}

#[test]
fn param_set_answers_the_new_value_and_refuses_like_px4() {
    let mut s = Sim::new();
    let before = s.v.param_table().hash();
    let v = values(&set(
        &mut s,
        "MPC_XY_VEL_MAX",
        8.0,
        MavParamType::MAV_PARAM_TYPE_REAL32,
    ));
    assert_eq!(v.len(), 1);
    assert_eq!(v[0].param_value, 8.0);
    assert_eq!(s.v.params().vel_xy_max, 8.0, "live");
    assert_ne!(s.v.param_table().hash(), before);
    // INT32 bytewise.
    let out = set(
        &mut s,
        "NAV_RCL_ACT",
        f32::from_bits(3),
        MavParamType::MAV_PARAM_TYPE_INT32,
    );
    assert_eq!(values(&out)[0].param_value.to_bits(), 3);
    assert_eq!(
        s.v.param_table().get("NAV_RCL_ACT"),
        Some(ParamValue::Int32(3))
    );
    // Unknown name, wrong type: PX4's texts, no PARAM_VALUE.
    let out = set(
        &mut s,
        "NO_SUCH_PARAM",
        1.0,
        MavParamType::MAV_PARAM_TYPE_REAL32,
    );
    assert!(values(&out).is_empty());
    assert_eq!(
        texts(&out),
        vec!["[pm] unknown param: NO_SUCH_PARAM".to_string()]
    );
    let out = set(
        &mut s,
        "COM_OF_LOSS_T",
        2.0,
        MavParamType::MAV_PARAM_TYPE_INT32,
    );
    assert!(values(&out).is_empty());
    assert_eq!(
        texts(&out),
        vec!["[pm] param types mismatch param: COM_OF_LOSS_T".to_string()]
    );
    // Out of range or not finite: the value stays and is shown.
    for bad in [-5.0, 100.0, f32::NAN] {
        let out = set(
            &mut s,
            "COM_OF_LOSS_T",
            bad,
            MavParamType::MAV_PARAM_TYPE_REAL32,
        );
        assert_eq!(values(&out)[0].param_value, 1.0);
        assert_eq!(
            texts(&out),
            vec!["[pm] value out of range: COM_OF_LOSS_T".to_string()]
        );
    }
    assert_eq!(s.v.params().of_loss_t_s, 1.0);
    // MPC_LAND_SPEED: SIH flies 0.65/0.7 of it.
    set(
        &mut s,
        "MPC_LAND_SPEED",
        1.4,
        MavParamType::MAV_PARAM_TYPE_REAL32,
    );
    assert!((s.v.params().land_speed - 1.3).abs() < 1e-6);
}

#[test]
fn a_longer_com_of_loss_t_set_over_the_wire_delays_the_offboard_failsafe() {
    let mut s = Sim::new();
    set(
        &mut s,
        "COM_OF_LOSS_T",
        3.0,
        MavParamType::MAV_PARAM_TYPE_REAL32,
    );
    s.run(1.5, Some(&vel_sp(0.0, 0.0, 0.0)), never);
    assert_eq!(acks(&s.arm())[0].1, MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(acks(&s.set_mode(6, 0)).len(), 2);
    s.run(6.0, Some(&vel_sp(0.0, 0.0, -1.0)), never);
    let stop = s.t;
    assert!(s.run(5.0, None, |v| v.in_failsafe()));
    let after = (s.t - stop).as_secs_f64();
    assert!(
        (2.9..3.2).contains(&after),
        "failsafe {after} s after the last setpoint"
    );
}

#[test]
fn mission_protocol_without_a_mission() {
    let mut s = Sim::new();
    for ty in [
        MavMissionType::MAV_MISSION_TYPE_MISSION,
        MavMissionType::MAV_MISSION_TYPE_FENCE,
        MavMissionType::MAV_MISSION_TYPE_RALLY,
    ] {
        let out = s.send(&MavMessage::MISSION_REQUEST_LIST(
            MISSION_REQUEST_LIST_DATA {
                target_system: 1,
                target_component: 1,
                mission_type: ty,
            },
        ));
        match out.as_slice() {
            [MavMessage::MISSION_COUNT(c)] => {
                assert_eq!((c.count, c.mission_type), (0, ty));
                assert_eq!((c.target_system, c.target_component), (255, 190));
            }
            o => panic!("{o:?}"),
        }
    }
    let ack = |out: Vec<MavMessage>| match out.as_slice() {
        [MavMessage::MISSION_ACK(a)] => (a.mavtype, a.mission_type),
        o => panic!("{o:?}"),
    };
    use MavMissionResult::*;
    let all = MavMissionType::MAV_MISSION_TYPE_ALL;
    let out = s.send(&MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
        target_system: 1,
        target_component: 1,
        mission_type: all,
    }));
    assert_eq!(ack(out), (MAV_MISSION_ACCEPTED, all));
    let count = |n: u16| {
        MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: n,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        })
    };
    assert_eq!(ack(s.send(&count(0))).0, MAV_MISSION_ACCEPTED);
    assert_eq!(ack(s.send(&count(3))).0, MAV_MISSION_UNSUPPORTED);
    let out = s.send(&MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
        seq: 0,
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    }));
    assert_eq!(ack(out).0, MAV_MISSION_INVALID_SEQUENCE);
    let out = s.send(&MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
        target_system: 1,
        target_component: 1,
        ..Default::default()
    }));
    assert_eq!(ack(out).0, MAV_MISSION_DENIED);
    // Someone else's vehicle: silence.
    let out = s.send(&MavMessage::MISSION_REQUEST_LIST(
        MISSION_REQUEST_LIST_DATA {
            target_system: 2,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        },
    ));
    assert!(out.is_empty());
}

#[test]
fn gcs_link_streams_at_gcs_rates_and_commands_the_same_vehicle() {
    let mut v = Vehicle::new(3, VehicleParams::default());
    let mut count = std::collections::HashMap::<u32, u32>::new();
    let mut t = Duration::ZERO;
    while t < Duration::from_secs(10) {
        v.step(t, DT);
        for m in v.streams_on(t, Link::Gcs) {
            *count.entry(m.message_id()).or_default() += 1;
        }
        t += DT;
    }
    use crate::vehicle::stream_ids::*;
    let n = |id| count.get(&id).copied().unwrap_or(0);
    assert_eq!(n(HEARTBEAT), 10);
    assert_eq!(n(ATTITUDE), 500);
    assert_eq!(n(GLOBAL_POSITION_INT), 500);
    assert_eq!(n(LOCAL_POSITION_NED), 500);
    assert_eq!(n(SYS_STATUS), 10);
    assert_eq!(n(EXTENDED_SYS_STATE), 10);
    assert_eq!(n(BATTERY_STATUS), 5);
    assert_eq!(n(TIMESYNC), 0);
    // A mode switch from the GCS link is the vehicle's.
    let gcs_hdr = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };
    let out = v.handle_on(
        t,
        Link::Gcs,
        gcs_hdr,
        &long(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, 4.0, 5.0, 0.0, 0.0, 0.0, 0.0],
            3,
        ),
    );
    assert_eq!(acks(&out).len(), 2);
    assert_eq!(v.mode(), laei_link::px4::Px4Mode::RTL);
}

#[test]
fn statustext_is_gated_per_link() {
    let mut v = Vehicle::new(1, VehicleParams::default());
    let t = Duration::from_secs(3);
    v.step(t, DT);
    // A GCS on the GCS link only; the bridge (no GCS heartbeat) on the onboard link.
    let hdr = gcs();
    assert!(
        v.handle_on(t, Link::Gcs, hdr, &heartbeat(MavType::MAV_TYPE_GCS))
            .is_empty()
    );
    assert!(v.gcs_connected_on(t, Link::Gcs));
    assert!(!v.gcs_connected_on(t, Link::Onboard));
    // An ARM on the onboard link: its reply carries no text there...
    let out = v.handle_on(
        t,
        Link::Onboard,
        hdr,
        &long(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            1,
        ),
    );
    assert!(texts(&out).is_empty(), "{out:?}");
    // ...the GCS link gets "Armed by external command" with its next streams.
    let gcs_out = v.streams_on(t, Link::Gcs);
    assert!(
        texts(&gcs_out)
            .iter()
            .any(|t| t == "Armed by external command"),
        "{:?}",
        texts(&gcs_out)
    );
    assert!(texts(&v.streams_on(t, Link::Onboard)).is_empty());

    // An RTL asked for on the GCS link (armed, on the ground: it lands): the ACK, and no text
    // twice on the GCS link; the onboard link (no GCS) none.
    let out = v.handle_on(
        t,
        Link::Gcs,
        hdr,
        &long(MavCmd::MAV_CMD_NAV_LAND, [0.0; 7], 1),
    );
    assert_eq!(acks(&out).len(), 1);
    let later = v.streams_on(t, Link::Gcs);
    let land = |x: &[MavMessage]| {
        texts(x)
            .iter()
            .filter(|t| t.starts_with("Landing at"))
            .count()
    };
    assert_eq!(land(&out) + land(&later), 1, "{out:?} {later:?}");
    assert!(texts(&v.streams_on(t, Link::Onboard)).is_empty());
}

#[test]
fn an_undrained_link_queues_a_bounded_number_of_texts() {
    // sim/ and bench read only the onboard link: the GCS link's queue must not grow forever.
    let mut v = Vehicle::new(1, VehicleParams::default());
    let t = Duration::from_secs(3);
    v.step(t, DT);
    let _ = v.handle_on(t, Link::Gcs, gcs(), &heartbeat(MavType::MAV_TYPE_GCS));
    for _ in 0..500 {
        let _ = v.handle_on(
            t,
            Link::Onboard,
            gcs(),
            &long(MavCmd::MAV_CMD_NAV_LAND, [0.0; 7], 1),
        );
    }
    let queued = v.streams_on(t, Link::Gcs);
    let n = texts(&queued).len();
    assert!((1..=64).contains(&n), "{n}");
}
