#!/usr/bin/env python3
"""Independent PX4 stand-in (pymavlink) that flies `laei bridge` and judges its wire behaviour.

Shares no code with the Rust `mock_px4`; its PX4 facts come from docs/px4-sitl-observed.md (a real
PX4 SITL recording) and the brief. Usage:

    python tests/sitl_stub.py --port-file PATH --verdict PATH [--duration-max 90]
                              [--failsafe-test] [--expect-alt METRES] [--seed N]

It binds UDP 127.0.0.1:0, writes the port number to --port-file (atomically), and waits for the
bridge (`laei bridge --px4 udpout:127.0.0.1:PORT`) to send first; it answers the source address.
It then acts as PX4 sysid 1 / compid 1: HEARTBEAT 1 Hz, ATTITUDE 50 Hz, LOCAL_POSITION_NED 30 Hz,
GLOBAL_POSITION_INT 10 Hz, TIMESYNC 10 Hz (requests, tc1 = 0; client requests are answered),
EXTENDED_SYS_STATE 5 Hz, SYS_STATUS 5 Hz, BATTERY_STATUS / HOME_POSITION 0.5 Hz; COMMAND_LONG /
COMMAND_INT like PX4 (ARM needs > 2 Hz setpoints for >= 1 s, DO_SET_MODE acked twice, NAV_LAND,
NAV_RETURN_TO_LAUNCH, SET_MESSAGE_INTERVAL / REQUEST_MESSAGE accepted, anything else UNSUPPORTED,
other target systems ignored); point-mass kinematics with a 3 m/s^2 limit; offboard-loss failsafe to
AUTO.RTL after 1.0 s; auto-disarm 2 s after touchdown (10 s if armed and never took off).

It ends when the vehicle has flown and is landed and disarmed, or after --duration-max (failure
"timeout"), writes {"ok": bool, "failures": [str], "stats": {...}} to --verdict and exits 0. --failsafe-test: 3 s into OFFBOARD flight the stub switches
itself to AUTO.LOITER (a pilot taking over) and checks the bridge stops motion setpoints within 1 s
and sends no ARM / DO_SET_MODE(OFFBOARD) for the next 5 s (its HEARTBEAT announces the switch at
once; later OFFBOARD requests are DENIED); then it lands itself.
--expect-alt: the altitude the bridge was configured to fly at (else inferred from its cruise).
"""
import argparse, json, math, os, random, select, signal, socket, sys, time  # noqa: E401

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as A  # noqa: E402

ACCEPTED, TEMP_REJ, DENIED, UNSUPPORTED = 0, 1, 2, 3
ON_GROUND, IN_AIR, LANDING = 1, 2, 4
STANDBY, ACTIVE, CRITICAL = 3, 4, 5


px4_mode = lambda main, sub=0: (main << 16) | (sub << 24)  # noqa: E731
LOITER, RTL, LAND, OFFBOARD = px4_mode(4, 3), px4_mode(4, 5), px4_mode(4, 6), px4_mode(6)
MODE_NAMES = {LOITER: "AUTO.LOITER", RTL: "AUTO.RTL", LAND: "AUTO.LAND", OFFBOARD: "OFFBOARD"}
POS_BITS, VEL_BITS, ACC_BITS = 0x007, 0x038, 0x1C0
HOME_LAT, HOME_LON, HOME_ALT_MM = 473977430, 85455923, 489600  # as the SITL recording
ACCEL_MAX, TAU = 3.0, 0.35            # m/s^2 limit, first-order velocity time constant (s)
LAND_SPEED, LAND_CRAWL, RTL_ALT, RTL_SPEED = 0.7, 0.3, 5.0, 2.0
OFFBOARD_LOSS_T, STREAM_GAP, DISARM_LAND_T, DISARM_PREFLIGHT_T = 1.0, 0.5, 2.0, 10.0
TAKEOVER_AFTER, TAKEOVER_GRACE, TAKEOVER_WATCH = 3.0, 1.0, 5.0


class _Out:
    """File-like sink for pymavlink: every packed frame becomes one datagram to the peer."""

    def __init__(self, sock):
        self.sock, self.peer = sock, None

    def write(self, buf):
        if self.peer is not None:
            self.sock.sendto(bytes(buf), self.peer)


class Stub:
    def __init__(self, args, sock):
        self.args, self.sock = args, sock
        self.out = _Out(sock)
        self.mav = A.MAVLink(self.out, srcSystem=1, srcComponent=1)
        self.rx = A.MAVLink(None, srcSystem=1, srcComponent=1)
        self.rx.robust_parsing = True
        self.rng = random.Random(args.seed)
        self.t0 = time.monotonic()
        self.failures, self.done_reason = [], None
        # vehicle
        self.pos, self.vel, self.yaw = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 0.0
        self.armed, self.mode, self.landed = False, LOITER, ON_GROUND
        self.critical, self.took_off, self.ever_armed, self.rtl_descend = False, False, False, False
        self.arm_t = self.touchdown_t = None
        self.status_id, self.next_due = 0, {}
        self.sp, self.sp_t, self.stream_start = None, None, None  # the usable setpoint stream
        # observations of the bridge
        self.bridge_id, self.hb_times, self.hb_bad = None, [], []
        self.frames = {"v1": 0, "v2": 0, "bad": 0}
        self.sp_times, self.sp_bad, self.sp_motion_after, self.sp_after_takeover = [], [], [], 0
        self.cmds, self.ignored_cmds, self.other_msgs = [], 0, {}
        self.max_alt, self.max_horiz, self.cruise_alts = 0.0, 0.0, []
        self.failsafe_t = self.land_cmd_t = self.landed_t = self.disarm_t = None
        self.offboard_air_time, self.takeover_t, self.self_land_t = 0.0, None, None
        self.modes = [(0.0, "AUTO.LOITER", False)]

    def now(self):
        return time.monotonic() - self.t0

    # ------------------------------------------------------------------ receive
    def on_datagram(self, data, addr, t):
        if self.out.peer is None:
            self.out.peer = addr
        elif addr != self.out.peer:
            return  # only one bridge per stub
        try:
            msgs = self.rx.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - malformed input is a finding, not a crash
            msgs, self.frames["bad"] = [], self.frames["bad"] + 1
        for m in msgs:
            kind = "bad" if m.get_type() == "BAD_DATA" else ("v2" if m.get_msgbuf()[0] == 0xFD else "v1")
            self.frames[kind] += 1
            if kind != "bad":
                self.on_message(m, t)

    def on_message(self, m, t):
        kind = m.get_type()
        if kind == "HEARTBEAT":
            self.bridge_id = self.bridge_id or (m.get_srcSystem(), m.get_srcComponent())
            self.hb_times.append(t)
            if m.type != A.MAV_TYPE_ONBOARD_CONTROLLER or m.autopilot != A.MAV_AUTOPILOT_INVALID:
                self.hb_bad.append("t=%.2f type=%d autopilot=%d" % (t, m.type, m.autopilot))
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            self.on_setpoint(m, t)
        elif kind in ("COMMAND_LONG", "COMMAND_INT"):
            self.on_command(m, t)
        elif kind == "TIMESYNC":
            if m.tc1 == 0:  # a request: answer with our boot time in ns, as PX4 does
                self.mav.timesync_send(int((self.now() + 5.0) * 1e9), m.ts1)
        else:
            self.other_msgs[kind] = self.other_msgs.get(kind, 0) + 1

    def on_setpoint(self, m, t):
        self.sp_times.append(t)
        tm = m.type_mask
        vel = (m.vx, m.vy, m.vz)
        problems = [p for bad, p in (
            (m.coordinate_frame != A.MAV_FRAME_LOCAL_NED, "frame=%d" % m.coordinate_frame),
            (m.target_system != 1, "target_system=%d" % m.target_system),
            (tm & (POS_BITS | ACC_BITS) != (POS_BITS | ACC_BITS) or tm & VEL_BITS, "type_mask=0x%04x" % tm),
            (not all(math.isfinite(v) for v in vel), "non-finite velocity %s" % (vel,))) if bad]
        if problems:
            self.sp_bad.append("t=%.2f %s" % (t, " ".join(problems)))
        if self.takeover_t is not None and t > self.takeover_t:
            self.sp_after_takeover += 1
            in_watch = self.takeover_t + TAKEOVER_GRACE < t <= self.takeover_t + TAKEOVER_GRACE + TAKEOVER_WATCH
            if in_watch and math.hypot(*[v for v in vel if math.isfinite(v)] or [0]) > 0.1:
                self.sp_motion_after.append("t=%.2f v=(%.2f,%.2f,%.2f)" % (t, *vel))
        # PX4 only uses setpoints for itself, in LOCAL/BODY NED, with something not ignored.
        usable = (m.target_system == 1 and m.coordinate_frame in (A.MAV_FRAME_LOCAL_NED, A.MAV_FRAME_BODY_NED)
                  and (tm & (POS_BITS | VEL_BITS | ACC_BITS)) != (POS_BITS | VEL_BITS | ACC_BITS))
        if not usable:
            return
        if self.sp_t is None or t - self.sp_t > STREAM_GAP:
            self.stream_start = t
        self.sp, self.sp_t = m, t

    def stream_ok(self, t):
        """PX4's offboard signal: setpoints above 2 Hz, continuously for at least 1 s."""
        return (self.sp_t is not None and t - self.sp_t <= STREAM_GAP
                and t - self.stream_start >= 1.0)

    # ------------------------------------------------------------------ commands
    def on_command(self, m, t):
        if m.target_system not in (0, 1):  # PX4 also serves broadcast (0)
            self.ignored_cmds += 1
            return
        c, p1, p2, p3 = m.command, m.param1, m.param2, m.param3
        res, twice = UNSUPPORTED, False
        if c == A.MAV_CMD_COMPONENT_ARM_DISARM:
            if p1 >= 0.5:
                if self.armed:
                    res = ACCEPTED
                elif self.stream_ok(t):
                    res = ACCEPTED
                    self.set_armed(True, t)
                    self.text(6, "Armed by external command")
                else:
                    res = TEMP_REJ
                    self.text(2, "Arming denied: Resolve system health failures first")
            elif self.landed == ON_GROUND or int(p2) == 21196:
                res = ACCEPTED
                self.set_armed(False, t)
            else:
                res = DENIED
        elif c == A.MAV_CMD_DO_SET_MODE:
            main, sub = int(p2), int(p3)
            if not int(p1) & 1 or main not in range(1, 8):
                res = DENIED
            elif main == 6 and self.armed and not self.stream_ok(t):
                res = TEMP_REJ
            elif main == 6 and self.self_land_t is not None:
                res = DENIED  # --failsafe-test: the pilot keeps control after the watch window
            else:
                res, twice = ACCEPTED, True
                self.set_mode(px4_mode(main, sub if main == 4 else 0), t)
        elif c == A.MAV_CMD_NAV_LAND:
            res = ACCEPTED
            self.land_cmd_t = self.land_cmd_t or t
            self.set_mode(LAND, t)
            self.text(6, "Landing at current position")
        elif c == A.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            res = ACCEPTED
            self.set_mode(RTL, t)
        elif c in (A.MAV_CMD_SET_MESSAGE_INTERVAL, A.MAV_CMD_REQUEST_MESSAGE):
            res = ACCEPTED
        self.cmds.append({"t": round(t, 3), "command": c, "params": [round(p1, 3), round(p2, 3), round(p3, 3)],
                          "result": res})
        for _ in range(2 if twice else 1):  # real PX4 acked every accepted DO_SET_MODE twice
            self.mav.command_ack_send(c, res, 0, 0, m.get_srcSystem(), m.get_srcComponent())

    def set_armed(self, armed, t):
        if armed != self.armed:
            self.armed = armed
            if armed:
                self.ever_armed, self.arm_t, self.touchdown_t = True, t, None
            else:
                self.disarm_t, self.critical = t, False
            self.modes.append((round(t, 3), MODE_NAMES.get(self.mode, hex(self.mode)), armed))

    def set_mode(self, mode, t):
        if mode != self.mode:
            self.mode, self.rtl_descend, self.critical = mode, False, self.critical and mode == RTL
            self.modes.append((round(t, 3), MODE_NAMES.get(mode, hex(mode)), self.armed))

    def text(self, severity, s):
        """STATUSTEXT as PX4 sends it: 50-byte chunks sharing one id."""
        self.status_id = (self.status_id + 1) & 0xFFFF
        raw = s.encode()
        for seq, i in enumerate(range(0, len(raw), 50)):
            self.mav.statustext_send(severity, raw[i:i + 50], self.status_id, seq)

    # ------------------------------------------------------------------ dynamics
    def target_velocity(self, t):
        alt = -self.pos[2]
        if not self.armed:
            return [0.0, 0.0, 10.0 if alt > 0.0 else 0.0]  # disarmed in the air: it falls
        if self.mode == OFFBOARD:
            m = self.sp
            if m is None or t - self.sp_t > STREAM_GAP:
                return [0.0, 0.0, 0.0]
            tm = m.type_mask
            if not tm & VEL_BITS == VEL_BITS:
                v = [x if math.isfinite(x) else 0.0 for x in (m.vx, m.vy, m.vz)]
                if m.coordinate_frame == A.MAV_FRAME_BODY_NED:
                    c, s = math.cos(self.yaw), math.sin(self.yaw)
                    v = [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]
                return v
            if not tm & POS_BITS == POS_BITS:
                return [max(-3.0, min(3.0, 1.0 * (p - q))) for p, q in zip((m.x, m.y, m.z), self.pos)]
            return [0.0, 0.0, 0.0]
        if self.mode == RTL and self.landed == ON_GROUND:
            self.rtl_descend = True              # RTL on the ground: nowhere to return to
        if self.mode == RTL and not self.rtl_descend:
            d = math.hypot(*self.pos[:2])
            if alt < RTL_ALT - 0.3:
                return [0.0, 0.0, -1.5]          # climb to the return altitude first
            if d > 0.5:
                k = min(RTL_SPEED, 0.8 * d) / d
                return [-self.pos[0] * k, -self.pos[1] * k, 0.0]
            self.rtl_descend = True
        if self.mode == LAND or self.mode == RTL:
            return [0.0, 0.0, LAND_SPEED if alt > 1.0 else LAND_CRAWL]
        return [0.0, 0.0, 0.0]  # LOITER / other modes: hold

    def step(self, t, dt):
        vt = self.target_velocity(t)
        acc = [(a - b) / TAU for a, b in zip(vt, self.vel)]
        n = math.sqrt(sum(a * a for a in acc))
        if n > ACCEL_MAX:
            acc = [a * ACCEL_MAX / n for a in acc]
        self.vel = [v + a * dt for v, a in zip(self.vel, acc)]
        if self.pos[2] >= 0.0 and (not self.armed or vt[2] >= 0.0):
            self.vel = [0.0, 0.0, 0.0]  # resting on the ground
        self.pos = [p + v * dt for p, v in zip(self.pos, self.vel)]
        if self.pos[2] > 0.0:
            self.pos[2], self.vel[2] = 0.0, min(self.vel[2], 0.0)
        sp = self.sp
        if self.mode == OFFBOARD and sp is not None and math.isfinite(sp.yaw) and not sp.type_mask & 0x400:
            self.yaw += max(-dt, min(dt, math.atan2(math.sin(sp.yaw - self.yaw), math.cos(sp.yaw - self.yaw))))
        alt = -self.pos[2]
        self.max_alt = max(self.max_alt, alt)
        self.max_horiz = max(self.max_horiz, math.hypot(*self.pos[:2]))
        # landed state
        if self.landed == ON_GROUND and alt > 0.5:
            self.landed, self.took_off = IN_AIR, True
            self.text(6, "Takeoff detected")
        elif self.landed != ON_GROUND and alt <= 0.0:
            self.landed, self.touchdown_t, self.landed_t = ON_GROUND, t, t
            self.text(6, "Landing detected")
        elif self.landed == IN_AIR and (self.mode == LAND or (self.mode == RTL and self.rtl_descend)):
            self.landed = LANDING
        if self.landed == IN_AIR and self.mode == OFFBOARD and sp is not None and not sp.type_mask & VEL_BITS:
            if math.hypot(sp.vx, sp.vy) > 0.2:  # the bridge is cruising: its chosen altitude
                self.cruise_alts.append(alt)
        # offboard-loss failsafe (COM_OF_LOSS_T = 1 s, no RC -> AUTO.RTL)
        if self.armed and self.mode == OFFBOARD and (self.sp_t is None or t - self.sp_t > OFFBOARD_LOSS_T):
            self.failsafe_t = self.failsafe_t or t
            self.set_mode(RTL, t)
            self.critical = True
            self.text(2, "Failsafe activated")
        # auto-disarm
        if self.armed and self.landed == ON_GROUND:
            if self.touchdown_t is not None and t - self.touchdown_t >= DISARM_LAND_T:
                self.set_armed(False, t)
                self.text(6, "Disarmed by landing")
            elif not self.took_off and t - self.arm_t >= DISARM_PREFLIGHT_T:
                self.set_armed(False, t)
                self.text(6, "Disarmed by auto preflight disarming")
        # --failsafe-test: a pilot takes over, then later lands the vehicle
        if self.args.failsafe_test:
            if self.takeover_t is None and self.armed and self.mode == OFFBOARD and self.landed == IN_AIR:
                self.offboard_air_time += dt
                if self.offboard_air_time >= TAKEOVER_AFTER:
                    self.takeover_t = t
                    self.set_mode(LOITER, t)
                    self.next_due["hb"] = t  # announce the switch now, so the 1 s budget is the bridge's
            if (self.takeover_t is not None and self.self_land_t is None
                    and t >= self.takeover_t + TAKEOVER_GRACE + TAKEOVER_WATCH):
                self.self_land_t = t
                if self.mode not in (LAND, RTL) and self.armed:
                    self.set_mode(LAND, t)
        if self.ever_armed and not self.armed and self.landed == ON_GROUND and self.done_reason is None:
            self.done_reason = "landed and disarmed"

    # ------------------------------------------------------------------ streams
    def due(self, name, hz, t):
        nxt = self.next_due.get(name, t)
        if t + 1e-4 < nxt:
            return False
        self.next_due[name] = max(nxt + 1.0 / hz, t)
        return True

    def stream(self, t):
        if self.out.peer is None:
            return
        ms = int(t * 1000) + 5000  # PX4 had booted ~5 s before the client appeared in the recording
        noise = self.rng.gauss
        if self.due("hb", 1.0, t):
            main = (self.mode >> 16) & 0xFF  # observed: AUTO 0x1d / 0x9d, OFFBOARD armed 0x91
            flags = A.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (0x80 if self.armed else 0)
            flags |= {4: 0x1C, 6: 0x10}.get(main, 0x50)
            status = CRITICAL if self.critical else (ACTIVE if self.armed else STANDBY)
            self.mav.heartbeat_send(A.MAV_TYPE_QUADROTOR, A.MAV_AUTOPILOT_PX4, flags, self.mode, status, 3)
        if self.due("att", 50.0, t):
            self.mav.attitude_send(ms, noise(0, 0.0015), noise(0, 0.0015), self.yaw + noise(0, 0.003),
                                   noise(0, 0.006), noise(0, 0.006), noise(0, 0.006))
        if self.due("lpn", 30.0, t):
            p, v = self.pos, self.vel
            self.mav.local_position_ned_send(ms, p[0] + noise(0, 0.01), p[1] + noise(0, 0.01), p[2] + noise(0, 0.01),
                                             v[0] + noise(0, 0.0075), v[1] + noise(0, 0.0075), v[2] + noise(0, 0.0075))
        if self.due("gpi", 10.0, t):
            (x, y, z), v = self.pos, self.vel
            lat, lon = HOME_LAT + int(x / 111319.5 * 1e7), HOME_LON + int(y / 75197.0 * 1e7)  # 1 deg lon at 47.4 N
            self.mav.global_position_int_send(ms, lat, lon, HOME_ALT_MM - int(z * 1000), int(-z * 1000), int(v[0] * 100),
                                              int(v[1] * 100), int(v[2] * 100), int(math.degrees(self.yaw) % 360 * 100))
        if self.due("ts", 10.0, t):
            self.mav.timesync_send(0, ms * 1000000)
        if self.due("ess", 5.0, t):
            self.mav.extended_sys_state_send(0, self.landed)
        volt, remaining = int(16200 - 10 * t), max(0, int(100 - t / 2))
        if self.due("sys", 5.0, t):
            self.mav.sys_status_send(0x0300402F, 0x0301402F, 0x1320C83F, 264, volt, -100, remaining,
                                     0, 0, 0, 0, 0, 0, 0, 0, 1)
        if self.due("bat", 0.5, t):
            self.mav.battery_status_send(0, 1, 1, 32767, [volt] + [65535] * 9, -100, -1, -1, remaining, 0, 1)
        if self.due("home", 0.5, t):
            self.mav.home_position_send(HOME_LAT, HOME_LON, HOME_ALT_MM, 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                                        0.0, 0.0, 0.0, ms * 1000)

    # ------------------------------------------------------------------ verdict
    def fail(self, msg):
        self.failures.append(msg)

    def chk(self, bad, msg, *fmt):
        if bad:
            self.failures.append(msg % fmt if fmt else msg)

    @staticmethod
    def rate(ts):
        return (len(ts) - 1) / (ts[-1] - ts[0]) if len(ts) >= 3 and ts[-1] > ts[0] else None

    def judge(self):
        t_end, chk = self.now(), self.chk
        chk(self.done_reason is None and not self.failures, "timeout: not landed and disarmed after %.1f s", t_end)
        # 1. heartbeat; 2. MAVLink 2 only; 3. setpoint format
        hb_hz = self.rate(self.hb_times)
        chk(self.hb_bad, "heartbeat not ONBOARD_CONTROLLER/INVALID: %s (%d)", (self.hb_bad or [""])[0], len(self.hb_bad))
        chk(hb_hz is None, "fewer than 3 heartbeats from the bridge (%d)", len(self.hb_times))
        chk(hb_hz is not None and not 0.7 <= hb_hz <= 1.5, "heartbeat rate %.2f Hz outside 0.7..1.5", hb_hz or 0)
        chk(self.frames["v1"], "%d MAVLink 1 frames from the bridge", self.frames["v1"])
        chk(self.frames["bad"], "%d malformed frames from the bridge", self.frames["bad"])
        chk(self.sp_bad, "bad SET_POSITION_TARGET_LOCAL_NED: %s (%d)", (self.sp_bad or [""])[0], len(self.sp_bad))
        # 4. priming before the first ARM
        arms = [c for c in self.cmds if c["command"] == 400 and c["params"][0] >= 0.5]
        modes = [c for c in self.cmds if c["command"] == 176]
        offb = [c for c in modes if int(c["params"][1]) == 6]
        prime_s = prime_hz = None
        chk(not arms, "no ARM command")
        if arms:
            ta = arms[0]["t"]
            before = [s for s in self.sp_times if s <= ta]
            i = len(before) - 1
            while i > 0 and before[i] - before[i - 1] <= STREAM_GAP:
                i -= 1
            if not before or ta - before[-1] > 0.2:
                self.fail("no live setpoint stream when ARM was sent (t=%.2f)" % ta)
            else:
                prime_s = ta - before[i]
                prime_hz = (len(before) - i - 1) / prime_s if prime_s > 0 else 0.0
                chk(prime_s < 1.0, "setpoints streamed only %.2f s before ARM (need >= 1 s)", prime_s)
                # >= 20 Hz, with a 5 % allowance for scheduling jitter
                chk(prime_s > 0 and prime_hz < 19.0, "priming setpoint rate %.1f Hz < 20 Hz", prime_hz)
        # 5. ARM / OFFBOARD order, no spamming
        order = None
        if arms and offb:
            order = "arm_first" if self.cmds.index(arms[0]) < self.cmds.index(offb[0]) else "offboard_first"
        chk(not offb, "no DO_SET_MODE OFFBOARD")
        chk(len(arms) > 5, "ARM sent %d times (> 5)", len(arms))
        chk(len(modes) > 5, "DO_SET_MODE sent %d times (> 5)", len(modes))
        # 6. the flight; 7. the landing
        cruise = sorted(self.cruise_alts)[len(self.cruise_alts) // 2] if self.cruise_alts else None
        cmd_alt = self.args.expect_alt or cruise or self.max_alt
        chk(self.failsafe_t is not None, "offboard-loss failsafe at t=%.2f: setpoints stopped > 1 s in OFFBOARD",
            self.failsafe_t or 0)
        chk(not self.took_off, "the vehicle never took off")
        tk = self.takeover_t
        if not self.args.failsafe_test:
            chk(self.max_alt < 0.8 * cmd_alt, "max altitude %.2f m < 80 %% of commanded %.2f m", self.max_alt, cmd_alt)
            chk(self.max_horiz <= 1.0, "horizontal displacement %.2f m <= 1 m: no mission flown", self.max_horiz)
            chk(self.land_cmd_t is None, "no NAV_LAND command from the bridge")
        elif tk is None:
            self.fail("failsafe-test: never flew %.0f s in OFFBOARD, no takeover" % TAKEOVER_AFTER)
        else:
            chk(self.sp_motion_after, "motion setpoints > %.0f s after pilot takeover: %s (%d)", TAKEOVER_GRACE,
                (self.sp_motion_after or [""])[0], len(self.sp_motion_after))
            fight = [c for c in self.cmds if tk <= c["t"] <= tk + TAKEOVER_GRACE + TAKEOVER_WATCH and (
                (c["command"] == 400 and c["params"][0] >= 0.5) or (c["command"] == 176 and int(c["params"][1]) == 6))]
            chk(fight, "bridge fought for control after takeover: %s", fight[:3])
        sp_hz = self.rate(self.sp_times)
        r3 = lambda x: None if x is None else round(x, 3)  # noqa: E731
        stats = dict(
            duration_s=r3(t_end), end_reason=self.done_reason or "timeout", failsafe_test=self.args.failsafe_test,
            bridge_id=self.bridge_id, heartbeats=len(self.hb_times), heartbeat_hz=r3(hb_hz),
            frames_v2=self.frames["v2"], frames_v1=self.frames["v1"], frames_bad=self.frames["bad"],
            setpoints=len(self.sp_times), setpoint_hz=r3(sp_hz), priming_s=r3(prime_s), priming_hz=r3(prime_hz),
            arm_count=len(arms), set_mode_count=len(modes), order=order, commands=self.cmds,
            ignored_commands_other_target=self.ignored_cmds, other_messages=self.other_msgs,
            max_alt_m=r3(self.max_alt), commanded_alt_m=r3(cmd_alt), cruise_alt_m=r3(cruise),
            max_horizontal_m=r3(self.max_horiz), failsafe_t=r3(self.failsafe_t), land_cmd_t=r3(self.land_cmd_t),
            landed_t=r3(self.landed_t), disarm_t=r3(self.disarm_t), takeover_t=r3(tk),
            setpoints_after_takeover=self.sp_after_takeover, motion_setpoints_after_takeover=len(self.sp_motion_after),
            modes=self.modes)
        return {"ok": not self.failures, "failures": self.failures, "stats": stats}

    # ------------------------------------------------------------------ main loop
    def run(self):
        last, tail_until = self.now(), None
        while last < self.args.duration_max and (tail_until is None or last < tail_until):
            if self.done_reason is not None:
                # Keep streaming like a real PX4 for a few heartbeats, so the bridge sees the disarm.
                tail_until = tail_until or last + 3.0
            readable = select.select([self.sock], [], [], 0.005)[0]
            t = self.now()
            while readable:
                try:
                    data, addr = self.sock.recvfrom(65535)
                except BlockingIOError:
                    break
                self.on_datagram(data, addr, t)
            dt, last = t - last, t
            if self.out.peer is not None:
                self.step(t, min(dt, 0.05))
            self.stream(t)


def write_atomic(path, text):
    tmp = "%s.tmp.%d" % (path, os.getpid())
    with open(tmp, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--port-file", required=True)
    ap.add_argument("--verdict", required=True)
    ap.add_argument("--duration-max", type=float, default=90.0)
    ap.add_argument("--failsafe-test", action="store_true")
    ap.add_argument("--expect-alt", type=float, default=None, help="altitude (m) the bridge should reach")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    stub = Stub(args, sock)

    def on_term(signum, _frame):
        stub.fail("terminated by signal %d" % signum)
        write_atomic(args.verdict, json.dumps(stub.judge(), indent=1))
        sys.exit(0)

    signal.signal(signal.SIGTERM, on_term)
    write_atomic(args.port_file, str(sock.getsockname()[1]))
    stub.run()
    write_atomic(args.verdict, json.dumps(stub.judge(), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
