//! The supervisor core on a virtual clock: detection, recovery output order, backup takeover,
//! step-down, journal resume, operator requests.

use laei_config::Fleet;
use laei_mothership::supervisor::{Output, Role, Supervisor, SupervisorConfig, SupervisorEvent};
use laei_proto::dialect::*;
use std::time::Duration;

fn fleet() -> Fleet {
    Fleet::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../fleet.toml"
    )))
    .expect("fleet.toml")
}

fn ms(t: u64) -> Duration {
    Duration::from_millis(t)
}

fn state(id: u8, x: f32, y: f32, flags: LaeiUavFlags, battery: i8) -> MavMessage {
    MavMessage::LAEI_UAV_STATE(LAEI_UAV_STATE_DATA {
        time_boot_ms: 0,
        x,
        y,
        vx: 0.0,
        vy: 0.0,
        goal_x: 0.0,
        goal_y: 0.0,
        term: 1,
        epoch: 0,
        flags,
        guidance_age_ds: 0,
        uav_id: id,
        goal_id: 0,
        phase: LaeiPhase::LAEI_PHASE_MISSION,
        battery_remaining: battery,
        link_quality: 100,
        ..Default::default()
    })
}

fn flying() -> LaeiUavFlags {
    LaeiUavFlags::LAEI_UAV_FLAGS_OPERATIONAL | LaeiUavFlags::LAEI_UAV_FLAGS_PX4_LINK_OK
}

/// Every UAV reports at its start, every 100 ms, from `from` to `to` (ms); `skip` stays silent
/// after `silent_after`.
fn feed(
    s: &mut Supervisor,
    f: &Fleet,
    from: u64,
    to: u64,
    skip: Option<(u8, u64)>,
) -> Vec<(Duration, Output)> {
    let mut out = Vec::new();
    let mut t = from;
    while t <= to {
        for u in &f.uavs {
            let id = u.id as u8;
            if skip.is_some_and(|(k, after)| k == id && t > after) {
                continue;
            }
            let st = u.start();
            for o in s.on_message(
                ms(t),
                id,
                &state(id, st.x as f32, st.y as f32, flying(), 90),
            ) {
                out.push((ms(t), o));
            }
        }
        for o in s.tick(ms(t)) {
            out.push((ms(t), o));
        }
        t += 100;
    }
    out
}

fn events(out: &[(Duration, Output)]) -> Vec<(Duration, SupervisorEvent)> {
    out.iter()
        .filter_map(|(t, o)| match o {
            Output::Event(e) => Some((*t, e.clone())),
            _ => None,
        })
        .collect()
}

#[test]
fn a_silent_uav_is_failed_within_the_timeout_and_recovery_is_journalled_before_it_is_sent() {
    let f = fleet();
    let mut s = Supervisor::new(SupervisorConfig::from_fleet(&f, Role::Primary));
    let out = feed(&mut s, &f, 0, 5000, Some((3, 2000)));
    let ev = events(&out);
    let (t, _) = ev
        .iter()
        .find(|(_, e)| matches!(e, SupervisorEvent::UavFailed { id: 3, .. }))
        .expect("detected");
    // Last state at 2.0 s, timeout 1.0 s, ticks every 100 ms.
    assert!(*t > ms(3000) && *t <= ms(3200), "{t:?}");
    assert!(s.failed().contains(&3));
    assert_eq!(s.goals().len(), 4, "four goals for four survivors");
    // The snapshot with the new epoch comes before the first assignment of that epoch.
    let epoch = s.epoch();
    let first_send = out
        .iter()
        .position(|(_, o)| matches!(o, Output::Send(MavMessage::LAEI_GOAL_ASSIGNMENT(a)) if a.epoch == epoch))
        .expect("recovery goals sent");
    let journal = out
        .iter()
        .position(
            |(_, o)| matches!(o, Output::Journal(j) if j.epoch == epoch && j.failed.contains(&3)),
        )
        .expect("journalled");
    assert!(journal < first_send);
}

#[test]
fn failsafe_and_critical_battery_fail_at_once() {
    let f = fleet();
    let mut s = Supervisor::new(SupervisorConfig::from_fleet(&f, Role::Primary));
    feed(&mut s, &f, 0, 500, None);
    let o = s.on_message(
        ms(600),
        2,
        &state(2, -1.2, -0.5, LaeiUavFlags::LAEI_UAV_FLAGS_FAILSAFE, 80),
    );
    assert!(
        o.iter()
            .any(|x| matches!(x, Output::Event(SupervisorEvent::UavFailed { id: 2, .. })))
    );
    let o = s.on_message(ms(700), 4, &state(4, -1.2, 0.5, flying(), 10));
    assert!(o.iter().any(|x| matches!(x, Output::Event(SupervisorEvent::UavFailed { id: 4, reason, .. }) if reason.contains("battery"))));
    assert_eq!(s.failed().iter().copied().collect::<Vec<_>>(), vec![2, 4]);
}

/// Goals equal at the wire's f32 precision.
fn same_goals(a: &Supervisor, b: &Supervisor) -> bool {
    a.goals().len() == b.goals().len()
        && a.goals().iter().zip(b.goals()).all(|((i, g), (j, h))| {
            i == j
                && g.id == h.id
                && (g.pos[0] - h.pos[0]).abs() < 1e-6
                && (g.pos[1] - h.pos[1]).abs() < 1e-6
        })
}

fn heartbeat_of(out: &[Output]) -> Option<MavMessage> {
    out.iter().rev().find_map(|o| match o {
        Output::Send(m @ MavMessage::LAEI_SUPERVISOR_HEARTBEAT(_)) => Some(m.clone()),
        _ => None,
    })
}

#[test]
fn the_backup_mirrors_takes_over_with_a_higher_term_and_the_old_primary_steps_down() {
    let f = fleet();
    let mut p = Supervisor::new(SupervisorConfig::from_fleet(&f, Role::Primary));
    let mut b = Supervisor::new(SupervisorConfig::from_fleet(&f, Role::Backup));
    let (pid, bid) = (p.sysid(), b.sysid());
    assert!(p.active() && !b.active());
    // 3 s together: the backup mirrors the primary's heartbeats and assignments.
    let mut t = 0;
    while t <= 3000 {
        let out = p.tick(ms(t));
        for o in &out {
            if let Output::Send(m) = o {
                let _ = b.on_message(ms(t), pid, m);
            }
        }
        let _ = b.tick(ms(t));
        t += 20;
    }
    assert!(!b.active());
    assert_eq!(b.term(), 1);
    assert!(same_goals(&b, &p));
    // The primary dies at 3 s: the backup takes over after takeover_s (1.5 s).
    let mut took = None;
    while t <= 6000 {
        for o in b.tick(ms(t)) {
            if let Output::Event(SupervisorEvent::TookOver { term, .. }) = o {
                took = Some((ms(t), term));
            }
        }
        t += 20;
    }
    let (at, term) = took.expect("took over");
    assert_eq!(term, 2);
    assert!(at <= ms(3000 + 1500 + 40), "{at:?}");
    assert!(same_goals(&b, &p), "assignments preserved");
    // The old primary comes back (still term 1, active): it hears term 2 and steps down.
    let hb = heartbeat_of(&b.tick(ms(t + 300))).expect("heartbeat");
    let out = p.on_message(ms(t), bid, &hb);
    assert!(out.iter().any(|o| matches!(
        o,
        Output::Event(SupervisorEvent::SteppedDown { term: 2, .. })
    )));
    assert!(!p.active());
    assert_eq!(p.term(), 2);
    // In standby it sends no guidance.
    let out = p.tick(ms(t + 400));
    assert!(
        !out.iter()
            .any(|o| matches!(o, Output::Send(MavMessage::LAEI_GOAL_ASSIGNMENT(_))))
    );
}

#[test]
fn a_restarted_supervisor_resumes_its_journal_in_standby_then_takes_over_with_a_new_term() {
    let f = fleet();
    let mut s = Supervisor::new(SupervisorConfig::from_fleet(&f, Role::Primary));
    feed(&mut s, &f, 0, 4000, Some((3, 1000)));
    let snap = s.snapshot();
    assert!(snap.failed.contains(&3) && snap.epoch >= 1);
    let text = serde_json::to_string(&snap).expect("json");
    let back: laei_mothership::supervisor::Snapshot = serde_json::from_str(&text).expect("parse");
    let mut r = Supervisor::resume(SupervisorConfig::from_fleet(&f, Role::Primary), back);
    assert!(!r.active(), "listens first");
    assert_eq!(r.epoch(), snap.epoch);
    assert_eq!(r.failed(), s.failed());
    assert_eq!(r.goals(), s.goals());
    let mut took = false;
    for t in (0..=2000).step_by(20) {
        took |= r
            .tick(ms(t))
            .iter()
            .any(|o| matches!(o, Output::Event(SupervisorEvent::TookOver { .. })));
    }
    assert!(took && r.active());
    assert_eq!(r.term(), snap.term + 1);
}

#[test]
fn operator_requests_are_checked() {
    let f = fleet();
    let mut s = Supervisor::new(SupervisorConfig::from_fleet(&f, Role::Primary));
    feed(&mut s, &f, 0, 300, None);
    assert!(
        s.assign(ms(400), 3, 9.0, 0.0).is_err(),
        "outside the geofence"
    );
    assert!(s.assign(ms(400), 3, f64::NAN, 0.0).is_err());
    assert!(s.assign(ms(400), 42, 0.0, 0.0).is_err(), "no such UAV");
    let before = s.epoch();
    let out = s.assign(ms(400), 3, 0.5, 0.5).expect("ok");
    assert_eq!(s.epoch(), before + 1);
    assert!(matches!(out[0], Output::Journal(_)));
    let mut e = f.guidance;
    e.v_max = 7.0;
    let err = s.set_eta(None, e).expect_err("v_max out of range");
    assert!(err.to_string().contains("v_max"), "{err}");
    let mut b = Supervisor::new(SupervisorConfig::from_fleet(&f, Role::Backup));
    assert!(b.assign(ms(0), 1, 0.0, 0.0).is_err(), "standby refuses");
}

#[test]
fn losing_every_uav_at_once_is_a_lost_link_not_a_swarm_of_failures() {
    let f = fleet();
    let mut s = Supervisor::new(SupervisorConfig::from_fleet(&f, Role::Primary));
    let mut out = feed(&mut s, &f, 0, 2000, None);
    // The supervisor hears nobody for 5 s (its link is cut) …
    for t in (2100..7000).step_by(100) {
        out.extend(s.tick(ms(t)).into_iter().map(|o| (ms(t), o)));
    }
    assert!(
        events(&out)
            .iter()
            .all(|(_, e)| !matches!(e, SupervisorEvent::UavFailed { .. })),
        "no UAV is failed for the supervisor's own silence"
    );
    assert!(s.failed().is_empty());
    // … then hears them again, all but UAV 3, which is failed by its silence as usual.
    let out = feed(&mut s, &f, 7000, 9000, Some((3, 7000)));
    let failed: Vec<u8> = events(&out)
        .iter()
        .filter_map(|(_, e)| match e {
            SupervisorEvent::UavFailed { id, .. } => Some(*id),
            _ => None,
        })
        .collect();
    assert_eq!(failed, vec![3]);
}

fn active_heartbeat(term: u32) -> MavMessage {
    MavMessage::LAEI_SUPERVISOR_HEARTBEAT(LAEI_SUPERVISOR_HEARTBEAT_DATA {
        term,
        epoch: 0,
        failed: [0; 32],
        supervisor_id: 0,
        role: LaeiSupervisorRole::LAEI_SUPERVISOR_ROLE_PRIMARY,
        state: LaeiSupervisorState::LAEI_SUPERVISOR_STATE_ACTIVE,
        recoveries: 0,
        fleet_hash: 0,
    })
}

#[test]
fn a_term_at_u32_max_saturates_instead_of_wrapping_to_a_stale_zero() {
    let f = fleet();
    let mut b = Supervisor::new(SupervisorConfig::from_fleet(&f, Role::Backup));
    let pid = f.mothership.primary_sysid;
    // The leader (or a rogue on its id) reached term u32::MAX, then went silent.
    let _ = b.on_message(ms(0), pid, &active_heartbeat(u32::MAX));
    let mut took = None;
    for t in (0..4000).step_by(20) {
        for o in b.tick(ms(t)) {
            if let Output::Event(SupervisorEvent::TookOver { term, .. }) = o {
                took = Some(term);
            }
        }
    }
    // Before: u32::MAX + 1 wrapped to 0 and every bridge refused term 0 as stale.
    assert_eq!(took, Some(u32::MAX));
    assert_eq!(b.term(), u32::MAX);
}

#[test]
fn only_the_fleets_supervisor_ids_are_followed() {
    let f = fleet();
    let mut b = Supervisor::new(SupervisorConfig::from_fleet(&f, Role::Backup));
    // A rogue id with a huge term: not mirrored, not followed, counted.
    let _ = b.on_message(ms(0), 66, &active_heartbeat(1000));
    assert_eq!(b.term(), 0);
    assert!(b.peer().is_none());
    assert_eq!(b.stats().refused_not_supervisor, 1);
}

#[test]
fn its_own_system_id_from_another_sender_raises_an_alarm() {
    let f = fleet();
    let mut p = Supervisor::new(SupervisorConfig::from_fleet(&f, Role::Primary));
    let own = p.sysid();
    let mut alarms = 0;
    for t in (0..15_000).step_by(100) {
        for o in p.on_message(ms(t), own, &active_heartbeat(2)) {
            if let Output::Event(SupervisorEvent::OwnIdHeard { count, .. }) = o {
                alarms += 1;
                assert!(count >= 1);
            }
        }
    }
    // Raised at once, then at most every 10 s; every message counted; it keeps leading.
    assert_eq!(alarms, 2);
    assert_eq!(p.stats().own_id_heard, 150);
    assert!(p.active());
    assert_eq!(p.term(), 1);
}

#[test]
fn the_standby_refuses_to_mirror_guidance_a_bridge_would_refuse() {
    let f = fleet();
    let mut b = Supervisor::new(SupervisorConfig::from_fleet(&f, Role::Backup));
    let pid = f.mothership.primary_sysid;
    let _ = b.on_message(ms(0), pid, &active_heartbeat(1));
    let before = b.goals().clone();
    let uav = f.uavs[0].id as u8;
    for (x, y) in [(f32::NAN, 0.0), (0.0, f32::INFINITY), (50.0, 0.0)] {
        let out = b.on_message(
            ms(10),
            pid,
            &MavMessage::LAEI_GOAL_ASSIGNMENT(LAEI_GOAL_ASSIGNMENT_DATA {
                term: 1,
                epoch: u32::MAX,
                goal_x: x,
                goal_y: y,
                target_uav: uav,
                goal_id: 0,
            }),
        );
        assert!(
            out.iter()
                .any(|o| matches!(o, Output::Event(SupervisorEvent::MirrorRefused { .. }))),
            "({x}, {y})"
        );
        assert!(!out.iter().any(|o| matches!(o, Output::Journal(_))));
    }
    assert_eq!(b.goals(), &before);
    assert_eq!(b.stats().mirror_refused, 3);
}

/// Issue 20: a failed UAV that is heard again, healthy, is offered for reinstatement; reinstated,
/// it and the others fly the fleet file's goals again, one each (no two UAVs on one goal).
#[test]
fn a_failed_uav_heard_healthy_again_is_offered_and_reinstated_with_a_goal_of_its_own() {
    let f = fleet();
    let mut s = Supervisor::new(SupervisorConfig::from_fleet(&f, Role::Primary));
    feed(&mut s, &f, 0, 5000, Some((3, 2000)));
    assert!(s.failed().contains(&3));
    // Silent: not healthy, not offered, refused.
    assert!(s.reinstatable(ms(5000)).is_empty());
    let e = s.reinstate(ms(5000), 3).expect_err("silent");
    assert!(e.to_string().contains("not heard"), "{e}");
    // Heard again, healthy.
    feed(&mut s, &f, 5100, 6000, None);
    assert!(s.failed().contains(&3), "never reinstated by itself");
    assert_eq!(s.reinstatable(ms(6000)), vec![3]);
    let epoch = s.epoch();
    let out = s.reinstate(ms(6000), 3).expect("reinstated");
    assert!(s.failed().is_empty());
    assert!(s.epoch() > epoch);
    assert!(matches!(
        out.first(),
        Some(Output::Event(SupervisorEvent::Reinstated { id: 3, .. }))
    ));
    // Journalled before the first assignment of the new epoch, which UAV 3 gets too.
    let journal = out
        .iter()
        .position(|o| matches!(o, Output::Journal(j) if j.failed.is_empty()))
        .expect("journalled");
    let sent: Vec<u8> = out
        .iter()
        .filter_map(|o| match o {
            Output::Send(MavMessage::LAEI_GOAL_ASSIGNMENT(a)) if a.epoch == s.epoch() => {
                Some(a.target_uav)
            }
            _ => None,
        })
        .collect();
    assert!(sent.contains(&3), "{sent:?}");
    let first = out
        .iter()
        .position(|o| matches!(o, Output::Send(MavMessage::LAEI_GOAL_ASSIGNMENT(_))))
        .expect("sent");
    assert!(journal < first);
    // The fleet file's goals, each held by exactly one UAV.
    let mut held: Vec<[i64; 2]> = s
        .goals()
        .values()
        .map(|g| [(g.pos[0] * 1e6) as i64, (g.pos[1] * 1e6) as i64])
        .collect();
    held.sort_unstable();
    let mut planned: Vec<[i64; 2]> = f
        .uavs
        .iter()
        .map(|u| [(u.goal().x * 1e6) as i64, (u.goal().y * 1e6) as i64])
        .collect();
    planned.sort_unstable();
    assert_eq!(held, planned);
    // Not failed any more: refused.
    assert!(s.reinstate(ms(6100), 3).is_err());
}

/// The stall tests' world: fleet.toml, a primary supervisor over it, and its UAVs' goals in id
/// order.
fn stall_scene() -> (Fleet, Supervisor, Vec<(u8, laei_transforms::VmasPos)>) {
    let f = fleet();
    let s = Supervisor::new(SupervisorConfig::from_fleet(&f, Role::Primary));
    let goals = s.goals().iter().map(|(u, g)| (*u, g.vmas())).collect();
    (f, s, goals)
}

/// UAV `u` reports itself flying the mission at `p`.
fn report(s: &mut Supervisor, t: Duration, u: u8, p: laei_transforms::VmasPos) -> Vec<Output> {
    s.on_message(t, u, &state(u, p.x as f32, p.y as f32, flying(), 90))
}

#[test]
fn a_uav_stalled_beside_a_parked_neighbour_swaps_goals_with_it_and_the_swap_is_held() {
    let (_, mut s, goals) = stall_scene();
    let (stalled, parked) = (goals[0].0, goals[1].0);
    let (g_stalled, g_parked) = (goals[0].1, goals[1].1);
    // Held 0.15 short of the parked UAV, towards its own goal: every other UAV is on its goal.
    let dir = (g_stalled - g_parked) * (1.0 / g_stalled.distance(g_parked));
    let stuck = g_parked + dir * 0.15;
    let mut out = Vec::new();
    for k in 0..=150u64 {
        let t = ms(k * 100);
        for (u, g) in &goals {
            // After the swap the two fly to their new goals.
            let at = match s.goals().get(u).map(|g| g.vmas()) {
                Some(now) if *u == stalled && now == g_parked => g_parked,
                Some(now) if *u == parked && now == g_stalled => g_stalled,
                _ if *u == stalled => stuck,
                _ => *g,
            };
            out.extend(report(&mut s, t, *u, at).into_iter().map(|o| (t, o)));
        }
        out.extend(s.tick(t).into_iter().map(|o| (t, o)));
    }
    let ev = events(&out);
    let swaps: Vec<_> = ev
        .iter()
        .filter_map(|(t, e)| match e {
            SupervisorEvent::StallSwap { stalled, parked } => Some((*t, *stalled, *parked)),
            _ => None,
        })
        .collect();
    assert_eq!(swaps.len(), 1, "one swap: {ev:?}");
    let (t, a, b) = swaps[0];
    assert_eq!((a, b), (stalled, parked));
    assert!(
        t >= ms(3000) && t <= ms(5000),
        "after 3 s without progress: {t:?}"
    );
    assert_eq!(s.goals().get(&stalled).map(|g| g.vmas()), Some(g_parked));
    assert_eq!(s.goals().get(&parked).map(|g| g.vmas()), Some(g_stalled));
    assert!(
        !ev.iter()
            .any(|(_, e)| matches!(e, SupervisorEvent::Reassigned { .. })),
        "the pairwise exchange does not undo it: {ev:?}"
    );
    // Journalled before the guidance that carries it.
    let swap_at = out
        .iter()
        .position(|(_, o)| matches!(o, Output::Event(SupervisorEvent::StallSwap { .. })))
        .expect("swap event");
    assert!(matches!(out[swap_at - 1].1, Output::Journal(_)));
}

#[test]
fn a_uav_stalled_with_no_parked_neighbour_is_squeezed_and_released_once_it_moves() {
    let (f, mut s, goals) = stall_scene();
    let base = f.guidance;
    let stalled = goals[0].0;
    // Every other UAV on its goal; the stalled one held 1 unit short of its own, far from all.
    let mut stuck = goals[0].1;
    stuck.x -= 1.0;
    let mut squeezed_at = None;
    for k in 0..=120u64 {
        let t = ms(k * 100);
        // From 8 s on it moves again, closing 0.05 a step.
        let at = if k >= 80 {
            let mut p = stuck;
            p.x += (0.05 * (k - 79) as f64).min(1.0);
            p
        } else {
            stuck
        };
        for (u, g) in &goals {
            let p = if *u == stalled { at } else { *g };
            let _ = report(&mut s, t, *u, p);
        }
        let _ = s.tick(t);
        let e = s.eta_of(stalled).copied().expect("eta");
        if squeezed_at.is_none() && e.alpha_safe < base.alpha_safe {
            squeezed_at = Some(t);
            // ×0.8, but never below 2.5 UAV radii (0.12 → 0.125 with fleet.toml's).
            let want = (0.8 * base.alpha_safe).max(2.5 * f.mission.uav_radius);
            assert!((e.alpha_safe - want).abs() < 1e-9, "{e:?}");
            assert!((e.v_max - 0.5 * base.v_max).abs() < 1e-9, "{e:?}");
        }
        if k == 120 {
            assert!(
                e.alpha_safe >= base.alpha_safe,
                "released once it moves: {e:?}"
            );
        }
    }
    let t = squeezed_at.expect("squeezed");
    assert!(
        t >= ms(3000) && t <= ms(5000),
        "after 3 s without progress: {t:?}"
    );
    assert!(
        !s.goals().is_empty() && s.goals().get(&stalled).map(|g| g.vmas()) == Some(goals[0].1),
        "no swap without a parked neighbour"
    );
}

/// R6 squeezes past the static world only: two UAVs stalled side by side (a jam, each the
/// other's obstacle, neither on its goal to swap with) keep the fleet's α_safe between them.
#[test]
fn uavs_stalled_beside_each_other_are_not_squeezed_together() {
    let (f, mut s, goals) = stall_scene();
    let base = f.guidance;
    let (a, b) = (goals[0].0, goals[1].0);
    let mut pa = goals[0].1;
    pa.x -= 1.0;
    // Within PARKED_NEAR·α_safe of each other (2.5 × 0.15), 2 α_safe apart.
    let pb = laei_transforms::VmasPos::new(pa.x, pa.y + 2.0 * base.alpha_safe);
    for k in 0..=100u64 {
        let t = ms(k * 100);
        for (u, g) in &goals {
            let p = match *u {
                u if u == a => pa,
                u if u == b => pb,
                _ => *g,
            };
            let _ = report(&mut s, t, *u, p);
        }
        let _ = s.tick(t);
        for id in [a, b] {
            let e = s.eta_of(id).copied().expect("eta");
            assert!(
                e.alpha_safe >= base.alpha_safe,
                "UAV {id} squeezed beside another at {t:?}: {e:?}"
            );
        }
    }
}

#[test]
fn a_uav_on_the_ground_or_climbing_is_never_taken_for_stalled() {
    let f = fleet();
    let mut s = Supervisor::new(SupervisorConfig::from_fleet(&f, Role::Primary));
    let base = f.guidance;
    // 20 s at the starts, short of every goal: ready on the ground, then climbing.
    let mut out = Vec::new();
    for k in 0..=200u64 {
        let t = ms(k * 100);
        let phase = if k < 100 {
            LaeiPhase::LAEI_PHASE_READY
        } else {
            LaeiPhase::LAEI_PHASE_CLIMBING
        };
        for u in &f.uavs {
            let id = u.id as u8;
            let st = u.start();
            let mut m = state(id, st.x as f32, st.y as f32, flying(), 90);
            if let MavMessage::LAEI_UAV_STATE(d) = &mut m {
                d.phase = phase;
            }
            out.extend(s.on_message(t, id, &m));
        }
        out.extend(s.tick(t));
        for u in &f.uavs {
            let e = s.eta_of(u.id as u8).copied().expect("eta");
            assert!(
                e.alpha_safe >= base.alpha_safe,
                "UAV {} squeezed at {t:?} before its mission: {e:?}",
                u.id
            );
        }
    }
    assert!(
        !out.iter()
            .any(|o| matches!(o, Output::Event(SupervisorEvent::StallSwap { .. }))),
        "no stall swap before the mission"
    );
}
