//! The mission protocol, enough for a ground station to connect: the mock has no missions, fences
//! or rally points. MISSION_REQUEST_LIST → MISSION_COUNT 0 (its `mission_type`), MISSION_CLEAR_ALL
//! and an upload of 0 items → MISSION_ACK ACCEPTED; any other transfer is answered with an error
//! MISSION_ACK at once, so QGroundControl and MAVProxy never wait for a timeout. (PX4 would accept
//! uploads; AUTO.MISSION stays TEMPORARILY_REJECTED in the mock.)

use super::Vehicle;
use mavlink::MavHeader;
use mavlink::dialects::common::*;

impl Vehicle {
    pub(crate) fn mission_message(
        &mut self,
        header: MavHeader,
        msg: &MavMessage,
    ) -> Vec<MavMessage> {
        use MavMissionResult::*;
        let (target, component, mission_type, reply) = match msg {
            MavMessage::MISSION_REQUEST_LIST(r) => {
                (r.target_system, r.target_component, r.mission_type, None)
            }
            MavMessage::MISSION_CLEAR_ALL(c) => (
                c.target_system,
                c.target_component,
                c.mission_type,
                Some(MAV_MISSION_ACCEPTED),
            ),
            MavMessage::MISSION_COUNT(c) => {
                let r = if c.count == 0 {
                    MAV_MISSION_ACCEPTED
                } else {
                    MAV_MISSION_UNSUPPORTED
                };
                (c.target_system, c.target_component, c.mission_type, Some(r))
            }
            // Items asked for or sent outside a transfer: there is no item n.
            MavMessage::MISSION_REQUEST_INT(r) => (
                r.target_system,
                r.target_component,
                r.mission_type,
                Some(MAV_MISSION_INVALID_SEQUENCE),
            ),
            #[allow(deprecated)]
            MavMessage::MISSION_REQUEST(r) => (
                r.target_system,
                r.target_component,
                r.mission_type,
                Some(MAV_MISSION_INVALID_SEQUENCE),
            ),
            MavMessage::MISSION_REQUEST_PARTIAL_LIST(r) => (
                r.target_system,
                r.target_component,
                r.mission_type,
                Some(MAV_MISSION_INVALID_SEQUENCE),
            ),
            MavMessage::MISSION_ITEM_INT(i) => (
                i.target_system,
                i.target_component,
                i.mission_type,
                Some(MAV_MISSION_DENIED),
            ),
            #[allow(deprecated)]
            MavMessage::MISSION_ITEM(i) => (
                i.target_system,
                i.target_component,
                i.mission_type,
                Some(MAV_MISSION_DENIED),
            ),
            MavMessage::MISSION_WRITE_PARTIAL_LIST(w) => (
                w.target_system,
                w.target_component,
                w.mission_type,
                Some(MAV_MISSION_UNSUPPORTED),
            ),
            _ => return Vec::new(),
        };
        if !self.is_for_me(target, component) || target == 0 {
            return Vec::new();
        }
        let (to_sys, to_comp) = (header.system_id as u8, header.component_id);
        tracing::debug!(
            sysid = self.sysid,
            ?mission_type,
            ?reply,
            "mission protocol"
        );
        vec![match reply {
            None => MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                count: 0,
                target_system: to_sys,
                target_component: to_comp,
                mission_type,
                opaque_id: 0,
            }),
            Some(result) => MavMessage::MISSION_ACK(MISSION_ACK_DATA {
                target_system: to_sys,
                target_component: to_comp,
                mavtype: result,
                mission_type,
                opaque_id: 0,
            }),
        }]
    }
}
