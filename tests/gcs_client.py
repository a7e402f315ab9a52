#!/usr/bin/env python3
"""A ground station written with pymavlink (no code shared with ours) that checks `laei mock-px4`'s
GCS links the way QGroundControl and MAVProxy use PX4 SITL's (UDP 18570 + i). Usage:

    python tests/gcs_client.py --ports P1,P2,... --verdict PATH [--timeout 5]

For each GCS port it sends GCS heartbeats (MAV_TYPE_GCS, 255/190) from its own UDP socket and:
  * sees the vehicle's HEARTBEAT (QUADROTOR, PX4); all system ids distinct;
  * PARAM_REQUEST_LIST: every PARAM_VALUE index 0..count-1 arrives (the _HASH_CHECK, index -1 /
    65535, is not one of them); COM_OF_LOSS_T, MAV_SYS_ID are in it;
  * PARAM_REQUEST_READ COM_OF_LOSS_T: 1.0, REAL32; MAV_SYS_ID: INT32 bytewise = the system id;
  * PARAM_SET MPC_XY_VEL_MAX 8.0 (REAL32) and NAV_RCL_ACT 3 (INT32 bytewise): the PARAM_VALUE
    answers and a read back show the new values;
  * MISSION_REQUEST_LIST: MISSION_COUNT 0 for mission_type 0;
  * DO_SET_MODE OFFBOARD while disarmed (PX4 accepts it: px4-sitl-sih-offboard.tlog 5.46 s): ACK
    ACCEPTED and a heartbeat with custom_mode 0x00060000; then AUTO.LOITER (0x03040000) again.
On the first port a second ground station (another socket) heartbeats too: both get heartbeats.

Writes {"ok": bool, "failures": [str], "sysids": [int], "param_counts": [int]} to --verdict and
exits 0 (1 on a crash).
"""
import argparse, json, os, socket, struct, time  # noqa: E401

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as A  # noqa: E402

LOITER, OFFBOARD = 0x03040000, 0x00060000


def as_int(f):
    """The INT32 a PARAM_VALUE carries bytewise in its float field."""
    return struct.unpack("<i", struct.pack("<f", f))[0]


def as_float(i):
    return struct.unpack("<f", struct.pack("<i", i))[0]


class Gcs:
    def __init__(self, port, timeout):
        self.to = ("127.0.0.1", port)
        self.timeout = timeout
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.1)
        self.mav = A.MAVLink(None, srcSystem=255, srcComponent=190)
        self.rx = A.MAVLink(None, srcSystem=255, srcComponent=190)
        self.sysid = None
        self.last_beat = 0.0

    def send(self, msg):
        self.sock.sendto(msg.pack(self.mav), self.to)

    def beat(self):
        self.send(A.MAVLink_heartbeat_message(A.MAV_TYPE_GCS, A.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
        self.last_beat = time.monotonic()

    def recv(self):
        """Frames that arrived within 0.1 s (heartbeats to the vehicle once a second)."""
        if time.monotonic() - self.last_beat > 1.0:
            self.beat()
        try:
            data, _ = self.sock.recvfrom(65536)
        except socket.timeout:
            return []
        try:
            return self.rx.parse_buffer(data) or []
        except A.MAVError:
            return []

    def wait(self, pred, timeout=None):
        """The first message `pred` accepts, or None after the timeout."""
        end = time.monotonic() + (timeout or self.timeout)
        while time.monotonic() < end:
            for m in self.recv():
                if pred(m):
                    return m
        return None

    def heartbeat(self):
        return self.wait(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1)

    def read(self, name):
        self.send(A.MAVLink_param_request_read_message(self.sysid, 1, name.encode(), -1))
        return self.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name)

    def set(self, name, value, ptype):
        self.send(A.MAVLink_param_set_message(self.sysid, 1, name.encode(), value, ptype))
        return self.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name)

    def param_list(self):
        self.send(A.MAVLink_param_request_list_message(self.sysid, 1))
        seen, count = {}, None
        end = time.monotonic() + self.timeout
        while time.monotonic() < end and (count is None or len(seen) < count):
            for m in self.recv():
                if m.get_type() == "PARAM_VALUE" and m.param_index != 65535:
                    count = m.param_count
                    seen[m.param_index] = m
        return count, seen

    def set_mode(self, main, sub):
        self.send(A.MAVLink_command_long_message(
            self.sysid, 1, A.MAV_CMD_DO_SET_MODE, 0, 1, main, sub, 0, 0, 0, 0))
        return self.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == A.MAV_CMD_DO_SET_MODE)

    def mode_becomes(self, custom):
        return self.wait(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1
                         and m.custom_mode == custom, timeout=3.0)


def check(port, timeout, fail):
    g = Gcs(port, timeout)
    g.beat()
    hb = g.heartbeat()
    if hb is None:
        fail(f"{port}: no heartbeat")
        return None, 0
    g.sysid = hb.get_srcSystem()
    tag = f"{port} (sysid {g.sysid})"
    if (hb.type, hb.autopilot) != (A.MAV_TYPE_QUADROTOR, A.MAV_AUTOPILOT_PX4):
        fail(f"{tag}: heartbeat type/autopilot {hb.type}/{hb.autopilot}")

    count, seen = g.param_list()
    if not count or sorted(seen) != list(range(count)):
        fail(f"{tag}: param list got {len(seen)} of {count}")
    names = {m.param_id for m in seen.values()}
    for n in ("COM_OF_LOSS_T", "MAV_SYS_ID", "COM_DISARM_LAND", "MPC_XY_VEL_MAX"):
        if n not in names:
            fail(f"{tag}: {n} not in the list")

    v = g.read("COM_OF_LOSS_T")
    if v is None or v.param_value != 1.0 or v.param_type != A.MAV_PARAM_TYPE_REAL32:
        fail(f"{tag}: COM_OF_LOSS_T read {v}")
    v = g.read("MAV_SYS_ID")
    if v is None or v.param_type != A.MAV_PARAM_TYPE_INT32 or as_int(v.param_value) != g.sysid:
        fail(f"{tag}: MAV_SYS_ID read {v}")

    v = g.set("MPC_XY_VEL_MAX", 8.0, A.MAV_PARAM_TYPE_REAL32)
    if v is None or v.param_value != 8.0:
        fail(f"{tag}: MPC_XY_VEL_MAX set answered {v}")
    v = g.read("MPC_XY_VEL_MAX")
    if v is None or v.param_value != 8.0:
        fail(f"{tag}: MPC_XY_VEL_MAX read back {v}")
    v = g.set("NAV_RCL_ACT", as_float(3), A.MAV_PARAM_TYPE_INT32)
    if v is None or as_int(v.param_value) != 3:
        fail(f"{tag}: NAV_RCL_ACT set answered {v}")
    v = g.read("NAV_RCL_ACT")
    if v is None or as_int(v.param_value) != 3:
        fail(f"{tag}: NAV_RCL_ACT read back {v}")

    g.send(A.MAVLink_mission_request_list_message(g.sysid, 1, 0))
    mc = g.wait(lambda m: m.get_type() == "MISSION_COUNT")
    if mc is None or mc.count != 0 or mc.mission_type != 0:
        fail(f"{tag}: MISSION_COUNT {mc}")

    ack = g.set_mode(6, 0)
    if ack is None or ack.result != A.MAV_RESULT_ACCEPTED:
        fail(f"{tag}: DO_SET_MODE OFFBOARD ack {ack}")
    if g.mode_becomes(OFFBOARD) is None:
        fail(f"{tag}: no OFFBOARD heartbeat")
    ack = g.set_mode(4, 3)
    if ack is None or ack.result != A.MAV_RESULT_ACCEPTED:
        fail(f"{tag}: DO_SET_MODE LOITER ack {ack}")
    if g.mode_becomes(LOITER) is None:
        fail(f"{tag}: no LOITER heartbeat")
    return g.sysid, count or 0


def two_peers(port, fail):
    a, b = Gcs(port, 3.0), Gcs(port, 3.0)
    a.beat()
    b.beat()
    got = [0, 0]
    end = time.monotonic() + 3.5
    while time.monotonic() < end and min(got) < 2:
        for i, g in enumerate((a, b)):
            got[i] += sum(1 for m in g.recv() if m.get_type() == "HEARTBEAT")
    if min(got) < 2:
        fail(f"{port}: two peers got {got} heartbeats")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ports", required=True)
    ap.add_argument("--verdict", required=True)
    ap.add_argument("--timeout", type=float, default=5.0)
    a = ap.parse_args()
    failures, sysids, counts = [], [], []
    ports = [int(p) for p in a.ports.split(",") if p]
    for p in ports:
        sysid, count = check(p, a.timeout, failures.append)
        sysids.append(sysid)
        counts.append(count)
    if len(set(sysids)) != len(ports) or None in sysids:
        failures.append(f"system ids not distinct: {sysids}")
    if ports:
        two_peers(ports[0], failures.append)
    verdict = {"ok": not failures, "failures": failures, "sysids": sysids, "param_counts": counts}
    tmp = a.verdict + ".tmp"
    with open(tmp, "w") as f:
        json.dump(verdict, f)
    os.replace(tmp, a.verdict)


if __name__ == "__main__":
    main()
