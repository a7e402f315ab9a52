//! What a harness does in the operator's place: launch once every UAV reports go.

use crate::answers::launch_answers;
use crate::{Client, FleetError};
use laei_mothership::status::UavStatus;
use std::time::Duration;

/// The checks a UAV reports no-go, by name.
pub fn no_go_checks(u: &UavStatus) -> Vec<&str> {
    u.checks
        .iter()
        .filter(|(_, v)| *v == "no-go")
        .map(|(k, _)| k.as_str())
        .collect()
}

/// What a harness does in the operator's place: waits until every UAV of the fleet reports go
/// (within `within`), then launches them all through the admin API, as `laei fleet launch`
/// does, and checks that each UAV accepted. Returns the seconds it waited for go.
pub async fn launch_when_go(c: &Client, n: usize, within: Duration) -> Result<f64, FleetError> {
    let started = tokio::time::Instant::now();
    loop {
        let status = c.status().await?;
        let go = status.uavs.iter().filter(|u| u.go).count();
        if go >= n && n > 0 {
            break;
        }
        if started.elapsed() > within {
            let no_go: Vec<String> = status
                .uavs
                .iter()
                .filter(|u| !u.go)
                .map(|u| format!("UAV {} {} ({})", u.id, go_column(u), u.phase))
                .collect();
            return Err(FleetError::NotGo {
                go,
                n,
                seconds: within.as_secs_f64(),
                no_go: no_go.join("; "),
            });
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    let waited = started.elapsed().as_secs_f64();
    let answer = c
        .call("POST", "/launch", Some(serde_json::json!({})))
        .await?;
    let report = launch_answers(c, &answer, answer_wait(n)).await?;
    let refused: Vec<String> = report
        .iter()
        .filter(|(_, r)| r["launched"] != true)
        .map(|(id, r)| format!("UAV {id}: {}", r["answer"].as_str().unwrap_or("?")))
        .collect();
    if !refused.is_empty() {
        return Err(FleetError::LaunchRefused(refused.join("; ")));
    }
    Ok(waited)
}

/// How long [`launch_when_go`] waits for every UAV's answer: `laei fleet launch`'s default 3 s,
/// and 0.2 s more per UAV beyond 15. At 50 UAVs on two cores (`laei scale`), every bridge
/// launched but some answers took over 3 s to come back through the loaded machine.
fn answer_wait(n: usize) -> f64 {
    3.0 + 0.2 * n.saturating_sub(15) as f64
}

/// `go`, or `no-go: check, check` from the UAV's checklist while it waits on the ground; once
/// launched the checklist no longer applies (it is never on the ground and ready in flight), so the
/// column says where the launch went instead.
pub fn go_column(u: &UavStatus) -> String {
    match u.phase.as_str() {
        "priming" | "arming" | "entering_offboard" | "climbing" | "mission" | "landing"
        | "returning" => return "launched".into(),
        "disarming" => return "aborted: disarming".into(),
        "landed" => return "landed".into(),
        "yielded" => return "yielded".into(),
        _ => {}
    }
    if u.go {
        return "go".into();
    }
    let failing = no_go_checks(u);
    if failing.is_empty() {
        "-".into()
    } else {
        format!("no-go: {}", failing.join(", "))
    }
}

#[cfg(test)]
mod tests {
    use super::go_column;
    use laei_mothership::status::UavStatus;

    fn uav(phase: &str, go: bool, failing: &[&str]) -> UavStatus {
        UavStatus {
            id: 1,
            phase: phase.into(),
            armed: false,
            offboard: false,
            mode: "guided".into(),
            position: None,
            velocity: None,
            goal: None,
            goal_id: None,
            distance: None,
            link_age_s: None,
            battery_pct: None,
            link_quality_pct: None,
            at_goal: false,
            failed: false,
            acked: None,
            flying: None,
            go,
            checks: failing
                .iter()
                .map(|c| (c.to_string(), "no-go".to_string()))
                .collect(),
            px4_mode: None,
            yield_reason: None,
            command_ack: None,
            assignment_ack: None,
            eta_ack: None,
            last_text: None,
        }
    }

    #[test]
    fn the_launch_column_shows_the_checklist_on_the_ground_and_the_launch_after_it() {
        assert_eq!(go_column(&uav("ready", true, &[])), "go");
        assert_eq!(
            go_column(&uav("ready", false, &["px4_prearm", "neighbors"])),
            "no-go: neighbors, px4_prearm"
        );
        // In flight the on_ground check fails by design: the column must not call that no-go.
        assert_eq!(
            go_column(&uav("climbing", false, &["on_ground"])),
            "launched"
        );
        assert_eq!(
            go_column(&uav("mission", false, &["on_ground"])),
            "launched"
        );
        assert_eq!(go_column(&uav("yielded", false, &[])), "yielded");
        assert_eq!(go_column(&uav("landed", false, &[])), "landed");
        assert_eq!(go_column(&uav("unknown", false, &[])), "-");
    }
}
