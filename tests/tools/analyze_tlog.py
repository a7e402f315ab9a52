#!/usr/bin/env python3
"""Analyse a PX4 SITL MAVLink .tlog and print the facts a PX4 emulator must reproduce.

Regenerates the numbers in docs/px4-sitl-observed.md:

    python tests/tools/analyze_tlog.py /work/shared/fixtures/px4-sitl/px4-sitl-sih-offboard.tlog

Needs pymavlink (pip install pymavlink).  Both link directions are in the file: PX4 is
sysid 1 / compid 1, the client is sysid 255 / compid 190.  Times are seconds since the
first frame in the file.  Output is Markdown (tables), one section per question.
"""
import math
import os
import statistics
import sys
from collections import Counter, defaultdict

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

PX4, CLIENT = 1, 255
# Messages pymavlink 2.4.x does not decode (PX4 sends them; ids from MAVLink XML).
UNKNOWN_NAMES = {8: "LINK_NODE_STATUS", 380: "TIME_ESTIMATE_TO_TARGET", 410: "EVENT",
                 411: "CURRENT_EVENT_SEQUENCE"}
MAIN = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD", 7: "STABILIZED"}
SUB = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND"}
LANDED = {0: "UNDEFINED", 1: "ON_GROUND", 2: "IN_AIR", 3: "TAKEOFF", 4: "LANDING"}
RESULT = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED", 4: "FAILED",
          5: "IN_PROGRESS", 6: "CANCELLED"}


def mode_name(custom_mode):
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    name = MAIN.get(main, str(main))
    return name + ("." + SUB.get(sub, str(sub)) if main == 4 else "")


def load(path):
    """Return [(t, sysid, compid, name, msg)] in file order; unknown frames decoded by header."""
    conn = mavutil.mavlink_connection(path)
    out, t0 = [], None
    while True:
        msg = conn.recv_match()
        if msg is None:
            break
        if t0 is None:
            t0 = msg._timestamp
        name = msg.get_type()
        sysid, compid = msg.get_srcSystem(), msg.get_srcComponent()
        if name.startswith("UNKNOWN_"):
            mid = int(name.split("_")[1])
            raw = bytes(msg.get_msgbuf())
            if raw and raw[0] == 0xFD and len(raw) > 7:
                sysid, compid = raw[5], raw[6]
            name = "%s(%d)" % (UNKNOWN_NAMES.get(mid, "UNKNOWN"), mid)
        out.append((msg._timestamp - t0, sysid, compid, name, msg))
    return out


def table(header, rows):
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for r in rows:
        print("| " + " | ".join(str(c) for c in r) + " |")
    print()


SENSOR_BITS = ["GYRO", "ACCEL", "MAG", "ABS_PRESSURE", "DIFF_PRESSURE", "GPS", "OPTICAL_FLOW",
               "VISION_POSITION", "LASER_POSITION", "EXT_GROUND_TRUTH", "ANGULAR_RATE_CONTROL",
               "ATTITUDE_STABILIZATION", "YAW_POSITION", "Z_ALTITUDE_CONTROL", "XY_POSITION_CONTROL",
               "MOTOR_OUTPUTS", "RC_RECEIVER", "GYRO2", "ACCEL2", "MAG2", "GEOFENCE", "AHRS", "TERRAIN",
               "REVERSE_MOTOR", "LOGGING", "BATTERY", "PROXIMITY", "SATCOM", "PREARM_CHECK",
               "OBSTACLE_AVOIDANCE", "PROPULSION", "EXTENSION_USED"]


def bits(v):
    return "+".join(SENSOR_BITS[i] for i in range(32) if v >> i & 1)


def f(x, nd=3):
    return ("%." + str(nd) + "f") % x


def main(path):
    recs = load(path)
    dur = recs[-1][0]
    px4 = [r for r in recs if r[1] == PX4]
    cli = [r for r in recs if r[1] == CLIENT]
    by = defaultdict(list)
    for r in px4:
        by[r[3]].append(r)
    hbs = by["HEARTBEAT"]
    # PX4 SITL (lockstep) may run slower than the wall clock the tlog stamps: map wall -> boot time.
    att_all = by["ATTITUDE"]
    ratio = (att_all[-1][4].time_boot_ms - att_all[0][4].time_boot_ms) / 1000.0 / (att_all[-1][0] - att_all[0][0])

    def boot(t):
        """PX4 boot time (s) at wall time t, from the nearest ATTITUDE.time_boot_ms."""
        lo, hi = 0, len(att_all) - 1
        while lo < hi:
            mid = (lo + hi) // 2
            if att_all[mid][0] < t:
                lo = mid + 1
            else:
                hi = mid
        return att_all[lo][4].time_boot_ms / 1000.0

    # Arm interval: ARM accepted ack -> first heartbeat with SAFETY_ARMED cleared afterwards.
    arm_t = next((t for t, s, c, n, m in px4 if n == "COMMAND_ACK" and m.command == 400 and m.result == 0), None)
    disarm_t = None
    if arm_t is not None:
        disarm_t = next((t for t, s, c, n, m in hbs if t > arm_t and not m.base_mode & 128), None)
    end_arm = disarm_t if disarm_t is not None else dur
    print("# Analysis of %s\n" % os.path.basename(path))
    print("Duration %.3f s, %d frames (%d from PX4, %d from client). Armed (ARM ACK) at %s s, "
          "disarm heartbeat at %s.\n" % (dur, len(recs), len(px4), len(cli), f(arm_t) if arm_t else "-",
                                         f(disarm_t) if disarm_t else "never (not in file)"))
    print("PX4 clock / wall clock = %.3f (PX4 boot time %.3f..%.3f s). Rates below are per wall-clock second "
          "unless marked PX4-clock; durations are given as wall (PX4).\n" % (ratio, boot(0), boot(dur)))

    print("## 1. Messages sent by PX4 (sysid 1)\n")
    rows = []
    for name, lst in sorted(by.items(), key=lambda kv: -len(kv[1])):
        ts = [r[0] for r in lst]
        n_dis = sum(1 for t in ts if arm_t is None or t < arm_t)
        n_arm = len(ts) - n_dis
        comps = sorted({r[2] for r in lst})
        rows.append((name, len(ts), f(len(ts) / dur, 2), f(len(ts) / dur / ratio, 2), f(n_dis / arm_t, 2) if arm_t else "-",
                     f(n_arm / (end_arm - arm_t), 2) if arm_t else "-", f(ts[0]), f(ts[-1]),
                     ",".join(map(str, comps))))
    table(["message", "count", "Hz whole", "Hz PX4-clock", "Hz disarmed", "Hz armed", "first s", "last s", "compid"], rows)
    print("Client (sysid 255) sent: %s\n" % dict(Counter(r[3] for r in cli)))

    print("## 2. Field values\n")
    print("### HEARTBEAT changes (PX4)\n")
    rows, prev = [], None
    for t, s, c, n, m in hbs:
        key = (m.type, m.autopilot, m.base_mode, m.custom_mode, m.system_status, m.mavlink_version)
        if key != prev:
            rows.append((f(t), m.type, m.autopilot, "0x%02x" % m.base_mode, "0x%08x" % m.custom_mode,
                         mode_name(m.custom_mode), m.system_status, m.mavlink_version))
            prev = key
    table(["t s", "type", "autopilot", "base_mode", "custom_mode", "mode", "system_status", "mavlink_version"], rows)
    hb_dt = [b[0] - a[0] for a, b in zip(hbs, hbs[1:])]
    print("Heartbeat period (wall): mean %.3f s, min %.3f, max %.3f; PX4-clock mean %.3f s\n" % (
        statistics.mean(hb_dt), min(hb_dt), max(hb_dt), (boot(hbs[-1][0]) - boot(hbs[0][0])) / len(hb_dt)))
    for name, fields in (("CURRENT_MODE", ("standard_mode", "custom_mode", "intended_custom_mode")),
                         ("EXTENDED_SYS_STATE", ("vtol_state", "landed_state")),
                         ("SYS_STATUS", ("onboard_control_sensors_present", "onboard_control_sensors_enabled",
                                         "onboard_control_sensors_health",
                                         "onboard_control_sensors_health_extended"))):
        print("### %s changes\n" % name)
        rows, prev = [], None
        for t, s, c, n, m in by[name]:
            key = tuple(getattr(m, k) for k in fields)
            if key != prev:
                vals = [("0x%08x" % v if "sensors" in k or k.endswith("custom_mode") else v) for k, v in zip(fields, key)]
                if name == "EXTENDED_SYS_STATE":
                    vals[1] = "%d %s" % (key[1], LANDED.get(key[1], ""))
                rows.append([f(t)] + vals)
                prev = key
        table(["t s"] + list(fields), rows)
        if name == "SYS_STATUS":
            for r in rows:
                print("- t=%s health bits: %s" % (r[0], bits(int(r[3], 16))))
            print("- present bits: %s; enabled adds: %s\n" % (
                bits(by[name][0][4].onboard_control_sensors_present),
                bits(by[name][0][4].onboard_control_sensors_enabled & ~by[name][0][4].onboard_control_sensors_present)))
    ss = by["SYS_STATUS"]
    for k in ("voltage_battery", "current_battery", "battery_remaining", "load", "drop_rate_comm", "errors_comm"):
        v = [getattr(r[4], k) for r in ss]
        print("- SYS_STATUS.%s: first %s, min %s, max %s, last %s" % (k, v[0], min(v), max(v), v[-1]))
    print()
    for name in ("BATTERY_STATUS", "HOME_POSITION", "ALTITUDE", "GLOBAL_POSITION_INT", "GPS_RAW_INT",
                 "ESTIMATOR_STATUS", "MISSION_CURRENT", "VFR_HUD"):
        if by[name]:
            print("- first %s (t=%s): `%s`" % (name, f(by[name][0][0]), by[name][0][4].to_dict()))
    print()
    homes = sorted({(m.latitude, m.longitude, m.altitude) for t, s, c, n, m in by["HOME_POSITION"]})
    print("- HOME_POSITION distinct (lat, lon, alt mm): %s\n" % homes)
    ts = by["TIMESYNC"]
    nz = sum(1 for r in ts if r[4].tc1 != 0)
    d_ts1 = [(b[4].ts1 - a[4].ts1) / 1e9 for a, b in zip(ts, ts[1:])]
    print("- TIMESYNC from PX4: %d, with tc1 != 0: %d (answers); ts1 first %d ns, step mean %.4f s; "
          "client TIMESYNC frames: %d\n" % (len(ts), nz, ts[0][4].ts1, statistics.mean(d_ts1),
                                             sum(1 for r in cli if r[3] == "TIMESYNC")))
    rest_end = arm_t if arm_t else dur
    lp = [r for r in by["LOCAL_POSITION_NED"] if r[0] < rest_end]
    att = [r for r in by["ATTITUDE"] if r[0] < rest_end]
    print("### At rest (t < %.2f s, disarmed)\n" % rest_end)
    rows = []
    for k in ("x", "y", "z", "vx", "vy", "vz"):
        v = [getattr(r[4], k) for r in lp]
        rows.append(("LOCAL_POSITION_NED." + k, f(statistics.mean(v), 4), f(statistics.pstdev(v), 4), f(min(v), 4), f(max(v), 4)))
    for k in ("roll", "pitch", "yaw", "rollspeed", "pitchspeed", "yawspeed"):
        v = [getattr(r[4], k) for r in att]
        rows.append(("ATTITUDE." + k, f(statistics.mean(v), 4), f(statistics.pstdev(v), 4), f(min(v), 4), f(max(v), 4)))
    table(["field", "mean", "std", "min", "max"], rows)

    print("## 3. Commands and acks (in order)\n")
    rows = []
    for t, s, c, n, m in recs:
        if n in ("COMMAND_LONG", "COMMAND_INT"):
            ps = ",".join(("%g" % getattr(m, "param%d" % i)) for i in range(1, 8) if hasattr(m, "param%d" % i))
            rows.append((f(t), "%d/%d" % (s, c), n, m.command, "->%d/%d" % (m.target_system, m.target_component),
                         "conf=%d p=%s" % (getattr(m, "confirmation", 0), ps)))
        elif n == "COMMAND_ACK":
            rows.append((f(t), "%d/%d" % (s, c), n, m.command, "->%d/%d" % (m.target_system, m.target_component),
                         "result=%d %s progress=%d result_param2=%d" % (m.result, RESULT.get(m.result, ""),
                                                                        m.progress, m.result_param2)))
    table(["t s", "from", "msg", "command", "target", "details"], rows)

    print("## 4. STATUSTEXT\n")
    table(["t s", "severity", "id", "chunk", "text"],
          [(f(t), m.severity, m.id, m.chunk_seq, repr(m.text)) for t, s, c, n, m in by["STATUSTEXT"]])

    print("## 5. Setpoints and flight timeline\n")
    sp = [r for r in cli if r[3] == "SET_POSITION_TARGET_LOCAL_NED"]
    if sp:
        segs, cur = [], None
        for t, s, c, n, m in sp:
            key = (m.type_mask, m.coordinate_frame, m.target_system, m.target_component,
                   round(m.x, 2), round(m.y, 2), round(m.z, 2), m.vx, m.vy, m.vz, m.yaw)
            if cur is None or cur[0] != key:
                cur = [key, t, t, 0]
                segs.append(cur)
            cur[2] = t
            cur[3] += 1
        rows = []
        for key, a, b, cnt in segs:
            rows.append((f(a), f(b), cnt, f((cnt - 1) / (b - a), 1) if b > a else "-", "0x%04x (%d)" % (key[0], key[0]),
                         key[1], "%d/%d" % key[2:4], "pos=(%g,%g,%g) vel=(%g,%g,%g) yaw=%g" % key[4:]))
        table(["from s", "to s", "n", "Hz", "type_mask", "frame", "target", "values"], rows)
        dts = [b[0] - a[0] for a, b in zip(sp, sp[1:])]
        print("- setpoint interval mean %.4f s, max gap %.4f s; last setpoint at %s s\n" % (
            statistics.mean(dts), max(dts), f(sp[-1][0])))
    lps = by["LOCAL_POSITION_NED"]
    events = []
    for name, lst in (("HEARTBEAT", hbs), ("EXTENDED_SYS_STATE", by["EXTENDED_SYS_STATE"])):
        prev = None
        for t, s, c, n, m in lst:
            key = (mode_name(m.custom_mode), bool(m.base_mode & 128), m.system_status) if name == "HEARTBEAT" \
                else LANDED.get(m.landed_state)
            if key != prev:
                events.append((t, name, str(key)))
                prev = key
    for t, s, c, n, m in by["STATUSTEXT"]:
        events.append((t, "STATUSTEXT", m.text.strip()))
    if sp:
        events.append((sp[-1][0], "client", "last SET_POSITION_TARGET_LOCAL_NED"))
    for t, s, c, n, m in recs:
        if s == CLIENT and n == "COMMAND_LONG":
            events.append((t, "client", "COMMAND_LONG %d p1=%g p2=%g" % (m.command, m.param1, m.param2)))
    table(["t s", "source", "event"], [(f(t), a, b) for t, a, b in sorted(events)])

    def z_at(t):
        return min(lps, key=lambda r: abs(r[0] - t))[4]

    print("### Kinematics (LOCAL_POSITION_NED)\n")
    rows = []
    t_end = dur
    for a in range(0, int(t_end) + 1):
        m = z_at(a)
        rows.append((a, f(m.x, 2), f(m.y, 2), f(m.z, 2), f(m.vx, 2), f(m.vy, 2), f(m.vz, 2)))
    table(["t s", "x", "y", "z", "vx", "vy", "vz"], rows)
    off = next((t for t, s, c, n, m in px4 if n == "COMMAND_ACK" and m.command == 176 and m.result == 0
                and arm_t and t > arm_t), None)
    if off:
        fly = [r for r in lps if r[0] >= off]
        vz_min = min(r[4].vz for r in fly if r[0] < off + 10)
        t45 = next((r[0] for r in fly if r[4].z <= -4.5), None)
        zmin = min(r[4].z for r in fly)
        t_up = next((r[0] for r in fly if r[4].z < fly[0][4].z - 0.1), None)
        print("- after OFFBOARD ack at %.3f s: z starts rising (0.1 m) at +%.2f s (PX4 +%.2f), max climb rate %.2f m/s, "
              "z <= -4.5 m at %s s (+%.2f s, PX4 +%.2f s), min z %.2f m" % (
                  off, t_up - off, boot(t_up) - boot(off), -vz_min, f(t45), t45 - off, boot(t45) - boot(off), zmin))
    vel = [r for r in sp if r[4].type_mask & 0x7 == 0x7]
    if vel:
        v0 = vel[0][0]
        seg = [r for r in lps if v0 <= r[0] <= vel[-1][0] + 0.5]
        t63 = next((r[0] for r in seg if r[4].vx >= 0.632), None)
        t90 = next((r[0] for r in seg if r[4].vx >= 0.9), None)
        acc = max((b[4].vx - a[4].vx) / (b[0] - a[0]) for a, b in zip(seg, seg[1:]) if b[0] > a[0])
        dx = seg[-1][4].x - seg[0][4].x
        print("- velocity setpoints from %.3f s to %.3f s: vx reaches 0.63 m/s at +%s s (wall), 0.9 at +%s s, "
              "max accel %.2f m/s^2, max vx %.2f, dx %.2f m" % (
                  v0, vel[-1][0], f(t63 - v0, 2) if t63 else "-", f(t90 - v0, 2) if t90 else "-", acc,
                  max(r[4].vx for r in seg), dx))
    rtl = next((t for t, s, c, n, m in by["STATUSTEXT"] if "Failsafe" in m.text), None)
    land_cmd = next((t for t, s, c, n, m in cli if n == "COMMAND_LONG" and m.command == 21), None)
    if rtl and sp:
        print("- failsafe STATUSTEXT %.3f s (PX4 %.3f s) after the last setpoint" % (
            rtl - sp[-1][0], boot(rtl) - boot(sp[-1][0])))
    if rtl:
        seg = [r for r in lps if rtl <= r[0] <= (land_cmd or dur)]
        if seg:
            print("- RTL %.3f..%.3f s: z %.2f -> %.2f (min %.2f), max climb %.2f m/s, max horiz speed %.2f m/s" % (
                seg[0][0], seg[-1][0], seg[0][4].z, seg[-1][4].z, min(r[4].z for r in seg),
                -min(r[4].vz for r in seg), max(math.hypot(r[4].vx, r[4].vy) for r in seg)))
    if land_cmd:
        seg = [r for r in lps if r[0] >= land_cmd]
        vzs = [r[4].vz for r in seg]
        td = next((t for t, s, c, n, m in by["EXTENDED_SYS_STATE"] if t > land_cmd and m.landed_state == 1), None)
        mid = [r[4].vz for r in seg if r[4].z < -1.0]
        print("- LAND from %.3f s: max descent %.2f m/s, median descent while z<-1 m %.2f m/s, "
              "ON_GROUND at %s s, z_final %.2f" % (land_cmd, max(vzs), statistics.median(mid) if mid else 0,
                                                   f(td) if td else "-", seg[-1][4].z))
    print()
    print("## 6. Before the client's first HEARTBEAT\n")
    first_cli = cli[0][0] if cli else dur
    pre = Counter(r[3] for r in px4 if r[0] < first_cli)
    print("- client's first frame at %.3f s; PX4 frames before it: %d %s\n" % (first_cli, sum(pre.values()), dict(pre)))


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
