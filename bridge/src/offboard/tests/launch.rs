//! The launch gate: no ARM without a launch, the checklist, bounded ARM, HOLD on the ground.

use super::*;
use ld::LaeiAckResult::*;

fn events(out: &[Output]) -> Vec<&Event> {
    out.iter()
        .filter_map(|o| match o {
            Output::Event(e) => Some(e),
            _ => None,
        })
        .collect()
}

#[test]
fn a_ready_bridge_never_arms_or_streams_without_a_launch() {
    let mut b = bridge();
    // A minute on the ground with everything go: PX4 ready, a supervisor, every neighbour.
    let out = Script::ground().with_supervisor().run(&mut b, 0, 60_000);
    assert_eq!(b.phase(), &Phase::Ready);
    assert!(control_commands(&out).is_empty(), "no ARM, no OFFBOARD");
    assert!(setpoints(&out).is_empty(), "no setpoints on the ground");
    let state = last_state(&out).expect("publishes its state");
    assert!(state.flags.contains(ld::LaeiUavFlags::LAEI_UAV_FLAGS_GO));
    assert_eq!(state.phase, ld::LaeiPhase::LAEI_PHASE_READY);
    assert!(state.checks_failed.is_empty(), "{:?}", state.checks_failed);
    assert!(state.checks_passed.contains(
        ld::LaeiCheck::LAEI_CHECK_PX4_PREARM
            | ld::LaeiCheck::LAEI_CHECK_NEIGHBORS
            | ld::LaeiCheck::LAEI_CHECK_FLEET_MATCH
            | ld::LaeiCheck::LAEI_CHECK_SUPERVISOR
    ));
    assert_eq!(state.px4_custom_mode, Px4Mode::LOITER.custom_mode());
    // Without a supervisor the UAV cannot be launched: no-go, and it says why.
    let mut alone = bridge();
    let out = Script::ground().run(&mut alone, 0, 5000);
    let state = last_state(&out).expect("state");
    assert!(!state.flags.contains(ld::LaeiUavFlags::LAEI_UAV_FLAGS_GO));
    assert!(
        state
            .checks_failed
            .contains(ld::LaeiCheck::LAEI_CHECK_SUPERVISOR | ld::LaeiCheck::LAEI_CHECK_NEIGHBORS)
    );
}

#[test]
fn a_launch_from_the_leader_primes_then_arms() {
    let mut b = bridge();
    let px4 = Script::ground().with_supervisor();
    px4.run(&mut b, 0, 2000);
    let out = launch(&mut b, 2000, 1);
    assert_eq!(command_acks(&out), vec![(1, LAEI_ACK_RESULT_ACCEPTED)]);
    assert!(matches!(b.phase(), Phase::Priming { .. }));
    let out = px4.run(&mut b, 2000, 3400);
    assert!(setpoints(&out).len() >= 55);
    assert_eq!(
        control_commands(&out),
        vec![(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0)]
    );
    // A copy of the same command (the supervisor sends three) changes nothing and gets the
    // same answer, so one lost answer does not leave the operator guessing.
    let out = launch(&mut b, 3400, 1);
    assert_eq!(command_acks(&out), vec![(1, LAEI_ACK_RESULT_ACCEPTED)]);
    assert!(control_commands(&out).is_empty());
}

#[test]
fn a_launch_is_refused_while_no_go_and_says_why() {
    let mut b = bridge();
    let not_ready = Script {
        prearm: false,
        ..Script::ground().with_supervisor()
    };
    not_ready.run(&mut b, 0, 2000);
    let out = launch(&mut b, 2000, 1);
    assert_eq!(command_acks(&out), vec![(1, LAEI_ACK_RESULT_NO_GO)]);
    assert!(events(&out).iter().any(|e| matches!(e,
        Event::LaunchRefused { failed } if failed.contains(ld::LaeiCheck::LAEI_CHECK_PX4_PREARM))));
    let out = not_ready.run(&mut b, 2000, 6000);
    assert_eq!(b.phase(), &Phase::Ready);
    assert!(control_commands(&out).is_empty() && setpoints(&out).is_empty());
    // A forced launch overrides what an operator may (neighbours), never PX4's pre-arm checks.
    let out = mission_command(
        &mut b,
        6000,
        2,
        ld::LaeiCommand::LAEI_COMMAND_LAUNCH,
        ld::LaeiCommandFlags::LAEI_COMMAND_FLAGS_FORCE,
    );
    assert_eq!(command_acks(&out), vec![(2, LAEI_ACK_RESULT_NO_GO)]);
}

#[test]
fn a_forced_launch_overrides_unheard_neighbours_and_another_fleet_file() {
    let mut b = bridge();
    b.cfg.fleet_hash ^= 1; // this UAV flies another version of the fleet file
    let px4 = Script {
        neighbours: false,
        ..Script::ground().with_supervisor()
    };
    let out = px4.run(&mut b, 0, 4000);
    let state = last_state(&out).expect("state");
    assert!(
        state
            .checks_failed
            .contains(ld::LaeiCheck::LAEI_CHECK_FLEET_MATCH | ld::LaeiCheck::LAEI_CHECK_NEIGHBORS)
    );
    assert_eq!(
        command_acks(&launch(&mut b, 4000, 1)),
        vec![(1, LAEI_ACK_RESULT_NO_GO)]
    );
    let out = mission_command(
        &mut b,
        4100,
        2,
        ld::LaeiCommand::LAEI_COMMAND_LAUNCH,
        ld::LaeiCommandFlags::LAEI_COMMAND_FLAGS_FORCE,
    );
    assert_eq!(command_acks(&out), vec![(2, LAEI_ACK_RESULT_ACCEPTED)]);
    assert!(events(&out).contains(&&Event::LaunchAccepted { forced: true }));
}

#[test]
fn hold_on_the_ground_blocks_a_launch_until_start() {
    let mut b = bridge();
    let px4 = Script::ground().with_supervisor();
    px4.run(&mut b, 0, 2000);
    let hold = mission_command(
        &mut b,
        2000,
        1,
        ld::LaeiCommand::LAEI_COMMAND_HOLD,
        ld::LaeiCommandFlags::empty(),
    );
    assert_eq!(command_acks(&hold), vec![(1, LAEI_ACK_RESULT_ACCEPTED)]);
    let out = launch(&mut b, 2100, 2);
    assert_eq!(command_acks(&out), vec![(2, LAEI_ACK_RESULT_NO_GO)]);
    let out = px4.run(&mut b, 2100, 5000);
    assert!(control_commands(&out).is_empty() && setpoints(&out).is_empty());
    let _ = mission_command(
        &mut b,
        5000,
        3,
        ld::LaeiCommand::LAEI_COMMAND_START,
        ld::LaeiCommandFlags::empty(),
    );
    assert_eq!(
        command_acks(&launch(&mut b, 5100, 4)),
        vec![(4, LAEI_ACK_RESULT_ACCEPTED)]
    );
    // HOLD during priming, before any ARM, ends the launch.
    let _ = mission_command(
        &mut b,
        5200,
        5,
        ld::LaeiCommand::LAEI_COMMAND_HOLD,
        ld::LaeiCommandFlags::empty(),
    );
    let out = px4.run(&mut b, 5200, 9000);
    assert_eq!(b.phase(), &Phase::Ready);
    assert!(control_commands(&out).is_empty());
}

#[test]
fn arm_waits_for_px4_pre_arm_checks() {
    let mut b = auto_bridge();
    let booting = Script {
        prearm: false,
        ..Script::ground()
    };
    let out = booting.run(&mut b, 0, 6000);
    assert_eq!(b.phase(), &Phase::Ready, "not go while PX4's checks fail");
    assert!(control_commands(&out).is_empty());
    let out = Script::ground().run(&mut b, 6000, 7600);
    assert_eq!(
        control_commands(&out),
        vec![(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0)],
        "one ARM once the checks pass and the stream has run prime_s"
    );
}

#[test]
fn a_refusing_px4_gets_arm_attempts_arms_and_the_launch_is_abandoned_with_its_answer() {
    let mut b = auto_bridge();
    let px4 = Script::ground();
    let mut out = Vec::new();
    let mut t = 0;
    // PX4 refuses every ARM, as a vehicle that is not ready does.
    while t < 25_000 {
        let step = px4.run(&mut b, t, t + 20);
        let arms = control_commands(&step).len();
        out.extend(step);
        for _ in 0..arms {
            let _ = b.on_mavlink(
                ms(t + 10),
                &PX4,
                &MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                    severity: MavSeverity::MAV_SEVERITY_CRITICAL,
                    text: "Arming denied: Resolve system health failures first".into(),
                    ..Default::default()
                }),
            );
            out.extend(b.on_mavlink(
                ms(t + 10),
                &PX4,
                &ack(
                    MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                    MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
                ),
            ));
        }
        t += 20;
    }
    let arms = control_commands(&out).len();
    assert_eq!(arms, 3, "[px4] arm_attempts = 3 ARMs, never more");
    assert_eq!(b.phase(), &Phase::Ready, "abandoned back to ready");
    let abandoned = events(&out)
        .into_iter()
        .find_map(|e| match e {
            Event::LaunchAbandoned { reason } => Some(reason.clone()),
            _ => None,
        })
        .expect("reported");
    assert!(
        abandoned.contains("TEMPORARILY_REJECTED") && abandoned.contains("Arming denied"),
        "{abandoned}"
    );
    let told_the_swarm = out.iter().any(|o| {
        matches!(o, Output::Swarm(ld::MavMessage::STATUSTEXT(s))
            if s.text.to_str().is_ok_and(|t| t.starts_with("launch abandoned")))
    });
    assert!(told_the_swarm, "the console hears why");
    assert!(setpoints(&px4.run(&mut b, t, t + 5000)).is_empty());
}

#[test]
fn an_arm_without_an_answer_is_never_followed_by_another_in_that_launch() {
    let mut b = auto_bridge();
    let px4 = Script::ground();
    let out = px4.run(&mut b, 0, 20_000);
    // No ACK ever, and no heartbeat shows the vehicle armed: PX4 may have armed and been
    // disarmed since (issue 29's re-arm race), so the launch ends after its one ARM.
    assert_eq!(control_commands(&out).len(), 1);
    assert_eq!(b.phase(), &Phase::Ready);
    assert_eq!(b.counters().arm_requests, 1);
    assert!(
        out.iter().any(
            |o| matches!(o, Output::Event(Event::LaunchAbandoned { reason })
            if reason.contains("unanswered"))
        ),
        "says why"
    );
}

#[test]
fn offboard_refused_too_often_disarms_what_the_launch_armed_and_abandons() {
    let mut b = auto_bridge();
    let ground = Script::ground();
    let (t, _) = arm_answered(&mut b, &ground, MavResult::MAV_RESULT_ACCEPTED);
    // The first OFFBOARD request (sent on the ARM ACK) is refused too.
    let _ = b.on_mavlink(
        ms(t + 5),
        &PX4,
        &ack(
            MavCmd::MAV_CMD_DO_SET_MODE,
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
        ),
    );
    let armed = Script {
        armed: true,
        status: MavState::MAV_STATE_ACTIVE,
        ..ground.clone()
    };
    let mut out = Vec::new();
    let mut now = t;
    let mut disarmed = false;
    while now < t + 20_000 {
        let px4 = if disarmed { &ground } else { &armed };
        let step = px4.run(&mut b, now, now + 20);
        disarmed |= commands(&step).contains(&(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 0.0));
        let refusals = commands(&step)
            .iter()
            .filter(|c| c.0 == MavCmd::MAV_CMD_DO_SET_MODE)
            .count();
        out.extend(step);
        for _ in 0..refusals {
            out.extend(b.on_mavlink(
                ms(now + 5),
                &PX4,
                &ack(
                    MavCmd::MAV_CMD_DO_SET_MODE,
                    MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
                ),
            ));
        }
        now += 20;
    }
    let cmds = commands(&out);
    let offboard = cmds
        .iter()
        .filter(|c| c.0 == MavCmd::MAV_CMD_DO_SET_MODE)
        .count();
    assert_eq!(offboard, 2, "two more after the first (3 in all)");
    assert!(
        cmds.contains(&(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 0.0)),
        "disarms what it armed: {cmds:?}"
    );
    assert!(!cmds.contains(&(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0)));
    assert_eq!(b.phase(), &Phase::Ready);
}

#[test]
fn an_auto_launch_that_reached_arm_never_launches_again() {
    let mut b = auto_bridge();
    let px4 = Script::ground();
    let out = px4.run(&mut b, 0, 30_000);
    assert_eq!(
        control_commands(&out).len(),
        1,
        "one launch, its ARM unanswered"
    );
    let out = px4.run(&mut b, 30_000, 90_000);
    assert!(control_commands(&out).is_empty(), "and no second launch");
    assert!(setpoints(&out).is_empty());
}

#[test]
fn link_loss_on_the_ground_returns_to_waiting_and_ends_a_launch() {
    let mut b = auto_bridge();
    Script::ground().run(&mut b, 0, 600);
    assert!(matches!(b.phase(), Phase::Priming { .. }));
    let mut out = Vec::new();
    for t in (600..5000).step_by(20) {
        out.extend(b.tick(ms(t)));
    }
    assert_eq!(b.phase(), &Phase::WaitPx4);
    assert!(
        out.iter()
            .any(|o| matches!(o, Output::Event(Event::Px4Link(LinkEvent::Lost { .. }))))
    );
    assert!(control_commands(&out).is_empty());
    // …and waits, ready, without a restart; this auto-launch never reached ARM, so it may go.
    Script::ground().run(&mut b, 5000, 5400);
    assert!(
        matches!(b.phase(), Phase::Ready | Phase::Priming { .. }),
        "{:?}",
        b.phase()
    );
}

#[test]
fn a_pilots_mode_change_between_arm_attempts_ends_the_launch_without_another_arm() {
    // Issue 29, item 2: the first ARM refused, the pilot switches to POSCTL; the bridge used to
    // send two more ARMs in the pilot's mode.
    let mut b = auto_bridge();
    let ground = Script::ground();
    let (t, _) = arm_answered(&mut b, &ground, MavResult::MAV_RESULT_TEMPORARILY_REJECTED);
    assert!(
        matches!(b.phase(), Phase::Priming { .. }),
        "{:?}",
        b.phase()
    );
    let pilot = ground.mode(Px4Mode::POSCTL);
    let out = pilot.run(&mut b, t + 20, t + 20_000);
    assert!(
        control_commands(&out).is_empty(),
        "no ARM in the pilot's mode"
    );
    assert!(
        setpoints(&out).len() < 60,
        "the stream stops with the launch"
    );
    assert_eq!(b.phase(), &Phase::Ready);
    assert!(out.iter().any(
        |o| matches!(o, Output::Event(Event::LaunchAbandoned { reason })
        if reason.contains("POSCTL"))
    ));
}

#[test]
fn the_blocking_checks_are_logged_when_they_change_and_a_fleet_mismatch_names_both_hashes() {
    // Issue 29, item 9: a blocked launch used to be silent.
    let mut b = bridge();
    b.cfg.fleet_hash ^= 1;
    let px4 = Script::ground().with_supervisor();
    let out = px4.run(&mut b, 0, 6000);
    let logged: Vec<_> = out
        .iter()
        .filter_map(|o| match o {
            Output::Event(Event::Blocking { checks, detail }) => Some((*checks, detail.clone())),
            _ => None,
        })
        .collect();
    let (checks, detail) = logged.last().expect("the blocking checks are logged");
    assert!(
        checks.contains(ld::LaeiCheck::LAEI_CHECK_FLEET_MATCH),
        "{checks:?}"
    );
    let detail = detail.as_deref().expect("what differs");
    assert!(
        detail.contains(&format!("{:08x}", b.cfg.fleet_hash)) && detail.contains("fleet.toml"),
        "{detail}"
    );
    assert!(
        logged.len() <= 4,
        "logged on change, not every tick: {logged:?}"
    );
}

#[test]
fn a_hold_while_climbing_still_on_the_ground_disarms_in_offboard_and_is_ready_again() {
    // OFFBOARD has taken but the vehicle has not left the ground: the abort disarms it, and
    // PX4 staying in OFFBOARD meanwhile is what was asked for, not someone else's mode.
    let mut b = auto_bridge();
    let ground = Script::ground();
    let t = into_entering_offboard(&mut b, &ground);
    let offboard = Script {
        armed: true,
        status: MavState::MAV_STATE_ACTIVE,
        ..ground.mode(Px4Mode::OFFBOARD)
    };
    let _ = offboard.run(&mut b, t, t + 700);
    assert!(
        matches!(b.phase(), Phase::Climbing { .. }),
        "{:?}",
        b.phase()
    );
    let out = mission_command(
        &mut b,
        t + 700,
        1,
        ld::LaeiCommand::LAEI_COMMAND_HOLD,
        ld::LaeiCommandFlags::empty(),
    );
    assert_eq!(command_acks(&out), vec![(1, LAEI_ACK_RESULT_ACCEPTED)]);
    assert!(commands(&out).contains(&(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 0.0)));
    let _ = offboard.run(&mut b, t + 720, t + 2000);
    assert!(
        matches!(b.phase(), Phase::Disarming { .. }),
        "{:?}",
        b.phase()
    );
    let out = ground
        .mode(Px4Mode::OFFBOARD)
        .run(&mut b, t + 2000, t + 4000);
    assert_eq!(b.phase(), &Phase::Ready);
    assert!(control_commands(&out).is_empty());
}
