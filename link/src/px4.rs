//! PX4's flight-mode encoding on MAVLink and the vocabulary the bridge and mock share.
//!
//! PX4 sets `MAV_MODE_FLAG_CUSTOM_MODE_ENABLED` in `base_mode` and carries its own mode in
//! `custom_mode`: main mode in bits 16–23, sub mode in bits 24–31.

use mavlink::Message;
use mavlink::dialects::common::{MavMessage, MavModeFlag, MavResult};

/// PX4 main modes (`PX4_CUSTOM_MAIN_MODE_*`).
pub mod main_mode {
    pub const MANUAL: u8 = 1;
    pub const ALTCTL: u8 = 2;
    pub const POSCTL: u8 = 3;
    pub const AUTO: u8 = 4;
    pub const ACRO: u8 = 5;
    pub const OFFBOARD: u8 = 6;
    pub const STABILIZED: u8 = 7;
}

/// PX4 AUTO sub modes (`PX4_CUSTOM_SUB_MODE_AUTO_*`).
pub mod auto_sub {
    pub const READY: u8 = 1;
    pub const TAKEOFF: u8 = 2;
    pub const LOITER: u8 = 3;
    pub const MISSION: u8 = 4;
    pub const RTL: u8 = 5;
    pub const LAND: u8 = 6;
}

/// A PX4 flight mode as (main, sub).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Px4Mode {
    pub main: u8,
    pub sub: u8,
}

impl Px4Mode {
    pub const OFFBOARD: Px4Mode = Px4Mode {
        main: main_mode::OFFBOARD,
        sub: 0,
    };
    pub const LOITER: Px4Mode = Px4Mode {
        main: main_mode::AUTO,
        sub: auto_sub::LOITER,
    };
    pub const RTL: Px4Mode = Px4Mode {
        main: main_mode::AUTO,
        sub: auto_sub::RTL,
    };
    pub const LAND: Px4Mode = Px4Mode {
        main: main_mode::AUTO,
        sub: auto_sub::LAND,
    };
    pub const TAKEOFF: Px4Mode = Px4Mode {
        main: main_mode::AUTO,
        sub: auto_sub::TAKEOFF,
    };
    pub const ALTCTL: Px4Mode = Px4Mode {
        main: main_mode::ALTCTL,
        sub: 0,
    };
    pub const POSCTL: Px4Mode = Px4Mode {
        main: main_mode::POSCTL,
        sub: 0,
    };

    pub fn from_custom_mode(custom_mode: u32) -> Self {
        Self {
            main: ((custom_mode >> 16) & 0xff) as u8,
            sub: ((custom_mode >> 24) & 0xff) as u8,
        }
    }

    pub fn custom_mode(self) -> u32 {
        (u32::from(self.main) << 16) | (u32::from(self.sub) << 24)
    }

    pub fn is_offboard(self) -> bool {
        self.main == main_mode::OFFBOARD
    }

    pub fn name(self) -> String {
        use main_mode::*;
        let main = match self.main {
            MANUAL => "MANUAL",
            ALTCTL => "ALTCTL",
            POSCTL => "POSCTL",
            AUTO => "AUTO",
            ACRO => "ACRO",
            OFFBOARD => "OFFBOARD",
            STABILIZED => "STABILIZED",
            _ => return format!("MODE({}, {})", self.main, self.sub),
        };
        if self.main != AUTO {
            return main.to_string();
        }
        let sub = match self.sub {
            auto_sub::READY => "READY",
            auto_sub::TAKEOFF => "TAKEOFF",
            auto_sub::LOITER => "LOITER",
            auto_sub::MISSION => "MISSION",
            auto_sub::RTL => "RTL",
            auto_sub::LAND => "LAND",
            _ => return format!("AUTO.{}", self.sub),
        };
        format!("AUTO.{sub}")
    }
}

impl std::fmt::Display for Px4Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.name())
    }
}

/// Whether a heartbeat's `base_mode` says the vehicle is armed.
pub fn is_armed(base_mode: MavModeFlag) -> bool {
    base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
}

/// PX4's result as it prints it (`MAV_RESULT_TEMPORARILY_REJECTED` → `TEMPORARILY_REJECTED`).
pub fn result_name(r: MavResult) -> String {
    format!("{r:?}")
        .trim_start_matches("MAV_RESULT_")
        .to_string()
}

/// What the bridge reads from PX4's link: these streams are never turned off.
pub const BRIDGE_READS: [&str; 6] = [
    "HEARTBEAT",
    "LOCAL_POSITION_NED",
    "EXTENDED_SYS_STATE",
    "SYS_STATUS",
    "COMMAND_ACK",
    "STATUSTEXT",
];

/// The common-dialect id of the message called `name` (`"ATTITUDE"` → 30).
pub fn message_id(name: &str) -> Option<u32> {
    MavMessage::message_id_from_name(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn custom_mode_matches_px4_sitl() {
        // Seen on PX4 SITL: boots in AUTO.LOITER = 0x03040000.
        assert_eq!(Px4Mode::LOITER.custom_mode(), 0x0304_0000);
        assert_eq!(Px4Mode::from_custom_mode(0x0304_0000), Px4Mode::LOITER);
        assert_eq!(Px4Mode::OFFBOARD.custom_mode(), 0x0006_0000);
        assert_eq!(Px4Mode::RTL.custom_mode(), 0x0504_0000);
        assert_eq!(Px4Mode::from_custom_mode(0x0604_0000).name(), "AUTO.LAND");
        assert_eq!(
            result_name(MavResult::MAV_RESULT_TEMPORARILY_REJECTED),
            "TEMPORARILY_REJECTED"
        );
    }

    #[test]
    fn message_names_resolve_to_their_common_ids() {
        assert_eq!(message_id("ATTITUDE"), Some(30));
        assert_eq!(message_id("GLOBAL_POSITION_INT"), Some(33));
        assert_eq!(message_id("HIGHRES_IMU"), Some(105));
        assert_eq!(message_id("ATTITUDE_QUATERNION"), Some(31));
        assert_eq!(message_id("ODOMETRY"), Some(331));
        assert_eq!(message_id("attitude"), None);
        assert!(BRIDGE_READS.iter().all(|n| message_id(n).is_some()));
    }
}
