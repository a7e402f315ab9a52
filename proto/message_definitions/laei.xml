<?xml version="1.0"?>
<!-- The LAEI swarm link (docs/swarm-link.md): UAV state, guidance from the supervisor (goal
     assignment, the eta vector, mission commands), the supervisor heartbeat and acknowledgements.
     Positions and velocities are in the VMAS training frame (x east, y north, VMAS units), which is
     the frame the whole swarm shares; each bridge maps them into its vehicle's local NED itself.
     The message ids 52000-52009 are this dialect's; everything else comes from common.xml. -->
<mavlink>
  <include>common.xml</include>
  <dialect>52</dialect>
  <enums>
    <enum name="LAEI_UAV_FLAGS" bitmask="true">
      <description>Status bits in LAEI_UAV_STATE.flags.</description>
      <entry value="1" name="LAEI_UAV_FLAGS_OFFBOARD"><description>PX4 is in OFFBOARD under this bridge's setpoints.</description></entry>
      <entry value="2" name="LAEI_UAV_FLAGS_FALLBACK"><description>No fresh guidance for tau_comm: flying fallback local autonomy with the last valid assignment and eta.</description></entry>
      <entry value="4" name="LAEI_UAV_FLAGS_FAILSAFE"><description>PX4 took control (failsafe, pilot or another mode); the bridge has yielded.</description></entry>
      <entry value="8" name="LAEI_UAV_FLAGS_GOAL_REACHED"><description>Within the goal radius of the assigned goal.</description></entry>
      <entry value="16" name="LAEI_UAV_FLAGS_ARMED"><description>The vehicle is armed.</description></entry>
      <entry value="32" name="LAEI_UAV_FLAGS_OPERATIONAL"><description>Flying the mission (climbing or in the mission phase).</description></entry>
      <entry value="64" name="LAEI_UAV_FLAGS_PX4_LINK_OK"><description>PX4 heartbeats are arriving.</description></entry>
      <entry value="128" name="LAEI_UAV_FLAGS_LANDED"><description>Landed (or never took off).</description></entry>
      <entry value="256" name="LAEI_UAV_FLAGS_HOLDING"><description>Holding position on an operator's HOLD command.</description></entry>
      <entry value="512" name="LAEI_UAV_FLAGS_GO"><description>Ready on the ground and every launch check that must pass passes (checks_failed is 0): a LAUNCH would be accepted.</description></entry>
    </enum>
    <enum name="LAEI_CHECK" bitmask="true">
      <description>The launch checklist in LAEI_UAV_STATE.checks_passed / checks_failed; a check in neither does not apply (no peers in the fleet, no supervisor heard yet, an unsigned link).</description>
      <entry value="1" name="LAEI_CHECK_PX4_LINK"><description>PX4 heartbeats are arriving.</description></entry>
      <entry value="2" name="LAEI_CHECK_PX4_PREARM"><description>PX4 reports its pre-arm checks passing (SYS_STATUS health bit MAV_SYS_STATUS_PREARM_CHECK).</description></entry>
      <entry value="4" name="LAEI_CHECK_POSITION"><description>A valid local position from PX4.</description></entry>
      <entry value="8" name="LAEI_CHECK_CONTROLLER"><description>The controller is ready: the model loaded and its metadata checked, or the fallback controller chosen.</description></entry>
      <entry value="16" name="LAEI_CHECK_FLEET_MATCH"><description>The leading supervisor flies the same fleet file (LAEI_SUPERVISOR_HEARTBEAT.fleet_hash equals this UAV's).</description></entry>
      <entry value="32" name="LAEI_CHECK_SIGNED"><description>The swarm link is signed (not applicable when the fleet is unsigned).</description></entry>
      <entry value="64" name="LAEI_CHECK_NEIGHBORS"><description>Every other UAV of the fleet was heard on the swarm link within neighbor_timeout_s.</description></entry>
      <entry value="128" name="LAEI_CHECK_SUPERVISOR"><description>A leading supervisor was heard within tau_comm.</description></entry>
      <entry value="256" name="LAEI_CHECK_ON_GROUND"><description>Disarmed and on the ground (EXTENDED_SYS_STATE).</description></entry>
      <entry value="512" name="LAEI_CHECK_NOT_HOLDING"><description>No operator HOLD is in force.</description></entry>
    </enum>
    <enum name="LAEI_YIELD_REASON">
      <description>Why a bridge gave up control for the rest of its run (LAEI_UAV_STATE.yield_reason).</description>
      <entry value="0" name="LAEI_YIELD_REASON_NONE"><description>Not yielded.</description></entry>
      <entry value="1" name="LAEI_YIELD_REASON_FAILSAFE"><description>PX4 left OFFBOARD for a failsafe (px4_custom_mode says which mode).</description></entry>
      <entry value="2" name="LAEI_YIELD_REASON_MODE_CHANGED"><description>Someone else (a pilot or a ground station) changed PX4's mode.</description></entry>
      <entry value="3" name="LAEI_YIELD_REASON_OUTSIDE_DISARM"><description>The vehicle was disarmed, and not by this bridge.</description></entry>
      <entry value="4" name="LAEI_YIELD_REASON_PX4_LINK_LOST"><description>PX4's heartbeats stopped while this bridge had control.</description></entry>
      <entry value="5" name="LAEI_YIELD_REASON_OWN_STALL"><description>This bridge sent no setpoint for longer than PX4's offboard-loss time: PX4 has failed safe.</description></entry>
      <entry value="6" name="LAEI_YIELD_REASON_OPERATOR_RTL"><description>The operator sent the vehicle home (PX4 AUTO.RTL).</description></entry>
      <entry value="7" name="LAEI_YIELD_REASON_ALREADY_FLYING"><description>The vehicle was armed and flying under another controller.</description></entry>
      <entry value="8" name="LAEI_YIELD_REASON_UNKNOWN"><description>PX4's report lacked what the authority rule needs (its mode): the bridge cannot tell who flies the vehicle.</description></entry>
    </enum>
    <enum name="LAEI_COMMAND_FLAGS" bitmask="true">
      <entry value="1" name="LAEI_COMMAND_FLAGS_FORCE"><description>LAUNCH even though checks that an operator may override (fleet match, neighbours) fail.</description></entry>
    </enum>
    <enum name="LAEI_PHASE">
      <description>The bridge's mission phase.</description>
      <entry value="0" name="LAEI_PHASE_WAIT_PX4"/>
      <entry value="1" name="LAEI_PHASE_WAIT_POSITION"/>
      <entry value="2" name="LAEI_PHASE_PRIMING"/>
      <entry value="3" name="LAEI_PHASE_ARMING"/>
      <entry value="4" name="LAEI_PHASE_ENTERING_OFFBOARD"/>
      <entry value="5" name="LAEI_PHASE_CLIMBING"/>
      <entry value="6" name="LAEI_PHASE_MISSION"/>
      <entry value="7" name="LAEI_PHASE_LANDING"/>
      <entry value="8" name="LAEI_PHASE_LANDED"/>
      <entry value="9" name="LAEI_PHASE_YIELDED"/>
      <entry value="10" name="LAEI_PHASE_READY"><description>On the ground, waiting for a launch: sends PX4 only its heartbeat.</description></entry>
      <entry value="11" name="LAEI_PHASE_RETURNING"><description>Asked PX4 for RTL on an operator's command; yields once PX4 flies it.</description></entry>
      <entry value="12" name="LAEI_PHASE_DISARMING"><description>A launch aborted on the ground: disarming the vehicle this launch armed, then ready.</description></entry>
    </enum>
    <enum name="LAEI_SUPERVISOR_ROLE">
      <entry value="1" name="LAEI_SUPERVISOR_ROLE_PRIMARY"><description>Configured as the primary mothership.</description></entry>
      <entry value="2" name="LAEI_SUPERVISOR_ROLE_BACKUP"><description>Configured as the backup mothership.</description></entry>
    </enum>
    <enum name="LAEI_SUPERVISOR_STATE">
      <entry value="1" name="LAEI_SUPERVISOR_STATE_ACTIVE"><description>Supervising: its guidance is to be obeyed (if its term is the highest heard).</description></entry>
      <entry value="2" name="LAEI_SUPERVISOR_STATE_STANDBY"><description>Mirroring an active supervisor; sends no guidance.</description></entry>
    </enum>
    <enum name="LAEI_COMMAND">
      <entry value="1" name="LAEI_COMMAND_START"><description>Start (or resume) the mission.</description></entry>
      <entry value="2" name="LAEI_COMMAND_HOLD"><description>Hold position in OFFBOARD.</description></entry>
      <entry value="3" name="LAEI_COMMAND_LAND"><description>Land where you are (PX4 AUTO.LAND).</description></entry>
      <entry value="4" name="LAEI_COMMAND_RTL"><description>Return to launch (PX4 AUTO.RTL).</description></entry>
      <entry value="5" name="LAEI_COMMAND_LAUNCH"><description>Arm and fly the mission. Only a UAV that is ready on the ground and go accepts it.</description></entry>
    </enum>
    <enum name="LAEI_ACK_RESULT">
      <entry value="0" name="LAEI_ACK_RESULT_ACCEPTED"/>
      <entry value="1" name="LAEI_ACK_RESULT_STALE"><description>Older (term, epoch) than what the UAV already obeys.</description></entry>
      <entry value="2" name="LAEI_ACK_RESULT_OUT_OF_GEOFENCE"><description>The goal lies outside the mission bounds.</description></entry>
      <entry value="3" name="LAEI_ACK_RESULT_INVALID"><description>A value is out of range or not finite.</description></entry>
      <entry value="4" name="LAEI_ACK_RESULT_UNSUPPORTED"><description>Not possible in the UAV's current state.</description></entry>
      <entry value="5" name="LAEI_ACK_RESULT_NO_GO"><description>A LAUNCH refused: the launch checklist is no-go (LAEI_UAV_STATE.checks_failed says why).</description></entry>
    </enum>
  </enums>
  <messages>
    <message id="52000" name="LAEI_UAV_STATE">
      <description>A UAV's compact state, published by its bridge at 5 Hz or more to the supervisors and its neighbours.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Time since the bridge started.</field>
      <field type="uint8_t" name="uav_id">UAV id (fleet.toml).</field>
      <field type="float" name="x">Position x (east), VMAS units.</field>
      <field type="float" name="y">Position y (north), VMAS units.</field>
      <field type="float" name="vx">Velocity x, VMAS units per second.</field>
      <field type="float" name="vy">Velocity y, VMAS units per second.</field>
      <field type="uint8_t" name="goal_id">Goal being flown to (255: none).</field>
      <field type="float" name="goal_x">Goal x, VMAS units.</field>
      <field type="float" name="goal_y">Goal y, VMAS units.</field>
      <field type="uint32_t" name="term">Term of the supervisor whose guidance is obeyed (0: none yet).</field>
      <field type="uint32_t" name="epoch">Assignment epoch obeyed (0: the fleet file's goal).</field>
      <field type="uint16_t" name="flags" enum="LAEI_UAV_FLAGS" display="bitmask">Status bits.</field>
      <field type="uint8_t" name="phase" enum="LAEI_PHASE">Mission phase.</field>
      <field type="int8_t" name="battery_remaining" units="%">Battery left, -1 when unknown.</field>
      <field type="uint8_t" name="link_quality" units="%">Share of the PX4 position messages expected in the last second that arrived.</field>
      <field type="uint16_t" name="guidance_age_ds" units="ds">Time since the last valid guidance, 0.1 s units (65535: never).</field>
      <extensions/>
      <field type="uint16_t" name="checks_passed" enum="LAEI_CHECK" display="bitmask">Launch checks that pass.</field>
      <field type="uint16_t" name="checks_failed" enum="LAEI_CHECK" display="bitmask">Launch checks that fail (no-go while any is set).</field>
      <field type="uint32_t" name="px4_custom_mode">PX4's HEARTBEAT custom_mode (main mode in bits 16-23, sub mode in bits 24-31); 0: not heard.</field>
      <field type="uint8_t" name="yield_reason" enum="LAEI_YIELD_REASON">Why the bridge yielded (phase YIELDED).</field>
      <field type="uint32_t" name="fleet_hash">This UAV's fleet-file hash (Fleet::mission_hash), compared with the supervisor's.</field>
    </message>
    <message id="52001" name="LAEI_GOAL_ASSIGNMENT">
      <description>The goal one UAV is to fly to. Obeyed in (term, epoch) order; repeated until acknowledged.</description>
      <field type="uint8_t" name="target_uav">UAV id.</field>
      <field type="uint32_t" name="term">Supervisor term.</field>
      <field type="uint32_t" name="epoch">Assignment epoch (grows with every reassignment within a term).</field>
      <field type="uint8_t" name="goal_id">Goal id.</field>
      <field type="float" name="goal_x">Goal x, VMAS units.</field>
      <field type="float" name="goal_y">Goal y, VMAS units.</field>
    </message>
    <message id="52002" name="LAEI_ETA">
      <description>The parameter guidance eta for one UAV (or all), as the policy observes it.</description>
      <field type="uint8_t" name="target_uav">UAV id, 0 for every UAV.</field>
      <field type="uint32_t" name="term">Supervisor term.</field>
      <field type="uint32_t" name="epoch">Epoch it was set in.</field>
      <field type="float" name="alpha_safe">Safety margin, VMAS units.</field>
      <field type="float" name="alpha_avoid">Avoidance weight.</field>
      <field type="float" name="v_max">Speed bound, VMAS units per second.</field>
      <field type="float" name="tau_comm" units="s">Seconds without guidance before fallback autonomy.</field>
      <field type="float" name="tau_reassign">Reassignment threshold epsilon, VMAS units.</field>
      <field type="float" name="rho_recover">Recovery priority in [0, 1].</field>
    </message>
    <message id="52003" name="LAEI_SUPERVISOR_HEARTBEAT">
      <description>A mothership's heartbeat: role, term and the failed set, at 2 Hz or more.</description>
      <field type="uint8_t" name="supervisor_id">The supervisor's system id.</field>
      <field type="uint8_t" name="role" enum="LAEI_SUPERVISOR_ROLE">Configured role.</field>
      <field type="uint8_t" name="state" enum="LAEI_SUPERVISOR_STATE">Active or standby.</field>
      <field type="uint32_t" name="term">Term (grows on every takeover).</field>
      <field type="uint32_t" name="epoch">Current assignment epoch.</field>
      <field type="uint8_t[32]" name="failed">Bitmask of UAV ids marked failed (bit i of byte i/8 for id i).</field>
      <field type="uint8_t" name="recoveries">Recoveries run in this mission (saturating).</field>
      <extensions/>
      <field type="uint32_t" name="fleet_hash">The supervisor's fleet-file hash (0: not sent); a bridge whose hash differs is no-go.</field>
    </message>
    <message id="52004" name="LAEI_ACK">
      <description>A UAV's answer to guidance.</description>
      <field type="uint8_t" name="uav_id">The answering UAV.</field>
      <field type="uint32_t" name="acked_msgid">Message id answered (52001, 52002 or 52005).</field>
      <field type="uint32_t" name="term">Term of the answered message.</field>
      <field type="uint32_t" name="epoch">Epoch (or command sequence) of the answered message.</field>
      <field type="uint8_t" name="result" enum="LAEI_ACK_RESULT">Result.</field>
    </message>
    <message id="52005" name="LAEI_MISSION_COMMAND">
      <description>An operator's command relayed by the supervisor.</description>
      <field type="uint8_t" name="target_uav">UAV id, 0 for every UAV.</field>
      <field type="uint32_t" name="term">Supervisor term.</field>
      <field type="uint32_t" name="seq">Command sequence number (grows per command).</field>
      <field type="uint8_t" name="command" enum="LAEI_COMMAND">Command.</field>
      <extensions/>
      <field type="uint8_t" name="flags" enum="LAEI_COMMAND_FLAGS" display="bitmask">Command flags.</field>
    </message>
  </messages>
</mavlink>
