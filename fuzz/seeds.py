#!/usr/bin/env python3
"""Writes the seed corpora (fuzz/corpus/<target>/) from the repository's fixtures.

* px4_link: PX4 traffic from the real PX4 SITL recording tests/fixtures/px4-sitl/*.tlog.
* swarm_link, dialect_decode: the pymavlink golden frames of proto/tests/codec.rs, LAEI frames
  built from proto/message_definitions/laei.xml (CRC_EXTRA computed as MAVLink does), signed
  with the key the targets use, and PX4 frames from the recording (common is in the dialect).
* fleet_toml: fleet.toml and config/tests/fixtures/*.toml.
* model_metadata: models/*/metadata.json.

Run from anywhere: python3 fuzz/seeds.py. Only the standard library is needed.
"""
import hashlib
import pathlib
import shutil
import struct
import xml.etree.ElementTree as ET

ROOT = pathlib.Path(__file__).resolve().parent.parent
CORPUS = ROOT / "fuzz" / "corpus"
SIZES = {"uint64_t": 8, "int64_t": 8, "double": 8, "uint32_t": 4, "int32_t": 4, "float": 4,
         "uint16_t": 2, "int16_t": 2, "uint8_t": 1, "int8_t": 1, "char": 1}
PACK = {"uint64_t": "Q", "int64_t": "q", "double": "d", "uint32_t": "I", "int32_t": "i",
        "float": "f", "uint16_t": "H", "int16_t": "h", "uint8_t": "B", "int8_t": "b", "char": "B"}
# The key of laei_fuzz::swarm_key(): byte i = 7 i + 1.
KEY = bytes((7 * i + 1) & 0xFF for i in range(32))
SIGNING_T0 = 30_000_000_000_000


def x25(data, crc=0xFFFF):
    for b in data:
        tmp = b ^ (crc & 0xFF)
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


def laei_messages():
    """{name: (id, crc_extra, [(name, type, array_len)] in wire order)}."""
    out = {}
    for m in ET.parse(ROOT / "proto/message_definitions/laei.xml").iter("message"):
        fields = []
        for f in m.iter("field"):
            t = f.get("type")
            n = 0
            if "[" in t:
                t, n = t.split("[")[0], int(t.split("[")[1].rstrip("]"))
            fields.append((f.get("name"), t, n))
        fields.sort(key=lambda f: -SIZES[f[1]])  # stable: wire order
        crc = x25((m.get("name") + " ").encode())
        for name, t, n in fields:
            crc = x25((t + " ").encode(), crc)
            crc = x25((name + " ").encode(), crc)
            if n:
                crc = x25(bytes([n]), crc)
        out[m.get("name")] = (int(m.get("id")), (crc & 0xFF) ^ (crc >> 8), fields)
    return out


MSGS = laei_messages()


def payload(name, **values):
    _, _, fields = MSGS[name]
    out = b""
    for fname, t, n in fields:
        v = values.get(fname, [0] * n if n else 0)
        out += struct.pack("<" + PACK[t] * max(n, 1), *(v if n else [v]))
    return out.rstrip(b"\0") or b"\0"


def frame(name, sysid, compid, sequence=0, signed_ts=None, link_id=0, **values):
    msgid, extra, _ = MSGS[name]
    p = payload(name, **values)
    flags = 1 if signed_ts is not None else 0
    head = bytes([0xFD, len(p), flags, 0, sequence & 0xFF, sysid, compid]) + msgid.to_bytes(3, "little")
    crc = x25(head[1:] + p)
    crc = x25(bytes([extra]), crc)
    f = head + p + struct.pack("<H", crc)
    if signed_ts is not None:
        sig = bytes([link_id]) + signed_ts.to_bytes(6, "little")
        f += sig + hashlib.sha256(KEY + f + sig).digest()[:6]
    return f


def tlog_frames():
    """(time s, frame bytes) of every frame in the PX4 SITL recording."""
    data = (ROOT / "tests/fixtures/px4-sitl/px4-sitl-sih-offboard.tlog").read_bytes()
    at, out = 0, []
    while at + 8 < len(data):
        us = int.from_bytes(data[at:at + 8], "big")
        f = data[at + 8:]
        if f[0] == 0xFD:
            n = 12 + f[1] + (13 if f[2] & 1 else 0)
        elif f[0] == 0xFE:
            n = 8 + f[1]
        else:
            raise SystemExit(f"tlog: no frame at {at}")
        out.append((us / 1e6, f[:n]))
        at += 8 + n
    return out


def msgid(f):
    return int.from_bytes(f[7:10], "little") if f[0] == 0xFD else f[5]


def record(dt_s, data):
    return bytes([min(255, round(dt_s / 0.02))]) + struct.pack("<H", len(data)) + data


def write(target, name, data):
    d = CORPUS / target
    d.mkdir(parents=True, exist_ok=True)
    (d / name).write_bytes(data)


def px4_link(frames):
    px4 = [(t, f) for t, f in frames if f[5 if f[0] == 0xFD else 3] == 1]
    wanted = {0, 1, 32, 77, 245}  # HEARTBEAT SYS_STATUS LOCAL_POSITION_NED COMMAND_ACK EXTENDED_SYS_STATE

    def pick(ts, te, ids=wanted, limit=60):
        sel = [(t, f) for t, f in px4 if ts <= t < te and msgid(f) in ids]
        step = max(1, len(sel) // limit)
        return sel[::step][:limit]

    def records(sel):
        out, last = b"", sel[0][0] if sel else 0
        for t, f in sel:
            out += record(t - last, f)
            last = t
        return out

    t0 = px4[0][0]
    write("px4_link", "boot-datagrams", bytes([0]) + records(pick(t0, t0 + 6)))
    acks = pick(t0, t0 + 60, {77, 0}, 40)
    write("px4_link", "acks-and-modes", bytes([0]) + records(acks))
    # The RTL failsafe and the landing, while flying the mission (scripted PX4 in between).
    tail = pick(t0 + 25, t0 + 60, {0, 77, 245}, 40)
    write("px4_link", "mission-failsafe", bytes([6]) + records(tail))
    write("px4_link", "mission-unscripted", bytes([2]) + records(pick(t0 + 20, t0 + 30, wanted, 30)))
    # The same bytes as a TCP/serial stream cut at arbitrary places, with garbage between.
    stream = b"".join(f + b"\x00\x55" for _, f in pick(t0, t0 + 10, wanted, 30))
    write("px4_link", "stream-chunks",
          bytes([1]) + b"".join(record(0.02, stream[i:i + 61]) for i in range(0, len(stream), 61)))
    return [f for _, f in pick(t0, t0 + 60, wanted | {30, 31, 33, 230, 253}, 40)]


PYMAVLINK_SIGNED_HEARTBEAT = bytes.fromhex(
    "fd09010000fabe00000000000000060800040349d003141a99be1c001386221a0115")
PYMAVLINK_UNSIGNED_HEARTBEAT = bytes.fromhex("fd09000000fabe000000000000000608000403ae28")


def laei_frames(signed_ts=None):
    """A supervisor's guidance for UAV 1 and a peer's state, as the targets' senders make them."""
    ts = (lambda k: None) if signed_ts is None else (lambda k: signed_ts + k)
    return [
        frame("LAEI_SUPERVISOR_HEARTBEAT", 250, 190, 0, signed_ts=ts(0), supervisor_id=250,
              role=1, state=1, term=3, epoch=1, recoveries=0),
        frame("LAEI_GOAL_ASSIGNMENT", 250, 190, 1, signed_ts=ts(1), target_uav=1, term=3,
              epoch=2, goal_id=4, goal_x=1.0, goal_y=0.5),
        frame("LAEI_ETA", 250, 190, 2, signed_ts=ts(2), target_uav=0, term=3, epoch=2,
              alpha_safe=0.15, alpha_avoid=1.0, v_max=0.3, tau_comm=2.0, tau_reassign=0.05,
              rho_recover=0.0),
        frame("LAEI_MISSION_COMMAND", 250, 190, 3, signed_ts=ts(3), target_uav=1, term=3, seq=1,
              command=2),
        frame("LAEI_MISSION_COMMAND", 250, 190, 4, signed_ts=ts(4), target_uav=0, term=3, seq=2,
              command=3),
        frame("LAEI_UAV_STATE", 2, 191, 0, signed_ts=ts(5), time_boot_ms=1500, uav_id=2, x=-1.1,
              y=-0.5, vx=0.1, vy=0.0, goal_id=2, goal_x=1.2, goal_y=1.0, term=3, epoch=2,
              flags=1 | 32 | 64, phase=6, battery_remaining=80, link_quality=100,
              guidance_age_ds=3),
        frame("LAEI_ACK", 2, 191, 1, signed_ts=ts(6), uav_id=2, acked_msgid=52001, term=3,
              epoch=2, result=0),
    ]


def swarm_and_dialect(px4_frames):
    plain, signed = laei_frames(), laei_frames(SIGNING_T0 + 100)
    for flags, frames in [(0, plain), (1, signed)]:
        recs = b"".join(record(0.1, f) for f in frames)
        write("swarm_link", f"guidance-{'signed' if flags else 'unsigned'}", bytes([flags]) + recs)
        write("swarm_link", f"guidance-{'signed' if flags else 'unsigned'}-mission",
              bytes([flags | 4 | 8]) + recs)
        write("swarm_link", f"one-datagram-{'signed' if flags else 'unsigned'}",
              bytes([flags]) + record(0.02, b"".join(frames)))
    write("swarm_link", "pymavlink-heartbeats",
          bytes([0]) + record(0, PYMAVLINK_UNSIGNED_HEARTBEAT) + record(0, PYMAVLINK_SIGNED_HEARTBEAT))
    # Authentic senders: [sysid][selector][payload] (selector i < 128: the i-th LAEI message).
    order = ["LAEI_UAV_STATE", "LAEI_GOAL_ASSIGNMENT", "LAEI_ETA", "LAEI_SUPERVISOR_HEARTBEAT",
             "LAEI_ACK", "LAEI_MISSION_COMMAND"]

    def auth(sysid, name, **v):
        return record(0.1, bytes([sysid, order.index(name)]) + payload(name, **v))

    guidance = (auth(250, "LAEI_SUPERVISOR_HEARTBEAT", supervisor_id=250, role=1, state=1, term=3)
                + auth(250, "LAEI_GOAL_ASSIGNMENT", target_uav=1, term=3, epoch=2, goal_x=1.0, goal_y=0.5)
                + auth(250, "LAEI_ETA", target_uav=1, term=3, epoch=2, alpha_safe=0.2, alpha_avoid=1.0,
                       v_max=0.5, tau_comm=2.0, tau_reassign=0.05, rho_recover=0.5)
                + auth(2, "LAEI_UAV_STATE", time_boot_ms=1500, uav_id=2, x=-1.1, y=-0.9, phase=6, flags=97)
                + auth(251, "LAEI_SUPERVISOR_HEARTBEAT", supervisor_id=251, role=2, state=1, term=4)
                + auth(251, "LAEI_MISSION_COMMAND", target_uav=1, term=4, seq=1, command=4))
    for flags in [2, 3, 2 | 4 | 8, 3 | 4 | 8]:
        write("swarm_link", f"authentic-{flags}", bytes([flags]) + guidance)
    # dialect_decode: [flags][datagram], or [flags | 2][selector u16][payload].
    for i, f in enumerate(plain):
        write("dialect_decode", f"laei-{i}", bytes([0]) + f)
    for i, f in enumerate(signed):
        write("dialect_decode", f"laei-signed-{i}", bytes([1]) + f)
    write("dialect_decode", "laei-all-in-one", bytes([0]) + b"".join(plain))
    write("dialect_decode", "pymavlink-unsigned", bytes([0]) + PYMAVLINK_UNSIGNED_HEARTBEAT)
    write("dialect_decode", "pymavlink-signed", bytes([1]) + PYMAVLINK_SIGNED_HEARTBEAT)
    for f in px4_frames[:24]:
        write("dialect_decode", f"px4-{msgid(f)}-{x25(f):04x}", bytes([0]) + f)
    for i, name in enumerate(order):
        write("dialect_decode", f"payload-{name.lower()}",
              bytes([2]) + struct.pack("<H", 0x8000 | i) + payload(name, state=1, phase=6, command=1, role=1))


def configs():
    write("fleet_toml", "fleet.toml", (ROOT / "fleet.toml").read_bytes())
    for p in sorted((ROOT / "config/tests/fixtures").glob("*.toml")):
        write("fleet_toml", p.name, p.read_bytes())
    # fleet.toml with one value at an edge: the inputs that found the Duration overflows and the
    # missing layer transform (config/src/tests.rs), and the limits that are still valid.
    text = (ROOT / "fleet.toml").read_text()
    for key, old, new in [("heartbeat_timeout_s", "3.0", "1e20"), ("rate_hz", "10.0", "1e-300"),
                          ("layer_step_m", "0.0", "-10.0"), ("timeout_s", "150.0", "1e6"),
                          ("setpoint_rate_hz", "50.0", "1000.0"), ("hold_s", "2.0", "0.0")]:
        line = f"\n{key} = {old}"
        assert line in text, key
        write("fleet_toml", f"edge-{key}-{new}.toml", text.replace(line, f"\n{key} = {new}", 1).encode())
    for p in sorted((ROOT / "models").glob("*/metadata.json")):
        write("model_metadata", f"{p.parent.name}-metadata.json", p.read_bytes())


def main():
    # Self-check against pymavlink's golden heartbeat: its CRC (CRC_EXTRA 50) and its signature
    # (key bytes 0..31).
    u = PYMAVLINK_UNSIGNED_HEARTBEAT
    assert x25(bytes([50]), x25(u[1:19])) == int.from_bytes(u[19:21], "little")
    sgn = PYMAVLINK_SIGNED_HEARTBEAT
    assert hashlib.sha256(bytes(range(32)) + sgn[:28]).digest()[:6] == sgn[28:34]
    if CORPUS.exists():
        shutil.rmtree(CORPUS)
    frames = tlog_frames()
    px4 = px4_link(frames)
    swarm_and_dialect(px4)
    configs()
    for d in sorted(CORPUS.iterdir()):
        files = list(d.iterdir())
        print(f"{d.name}: {len(files)} seeds, {sum(f.stat().st_size for f in files)} bytes")


if __name__ == "__main__":
    main()
