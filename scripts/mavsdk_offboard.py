#!/usr/bin/env python3
"""One UAV's offboard mission flown with MAVSDK-Python: the peer `laei bench peer` measures.

The mission is the one `laei bridge` flies, with a plain controller instead of the learned policy:

1. connect, wait for the vehicle and its first LOCAL_POSITION_NED. Either MAVSDK-Python works:
   up to 3.x (and `mavsdk-grpc`) it starts its own `mavsdk_server` process and every call goes
   to it over gRPC; from 4.0 `mavsdk` is the native MAVSDK library, loaded into this process;
2. stream VelocityNedYaw setpoints at --rate Hz from here to the end: this script calls
   `offboard.set_velocity_ned` on a fixed-period timer. (MAVSDK's offboard plugin sends each new
   setpoint at once and resends the last one itself only after 50 ms without a new one, i.e. at
   20 Hz; at a faster call rate those resends never fire, so the wire carries exactly our rate.)
3. after --prime-s of setpoints (PX4 takes offboard once they arrive at > 2 Hz for >= 1 s): arm,
   offboard start;
4. climb to --alt at up to --climb-mps, then fly to the goal (--goal-north, --goal-east, metres in
   the vehicle's local NED frame) with a proportional velocity law limited to --v-max, and hold
   there, still streaming, until --duration seconds after the start;
5. land, and exit once landed (or after --land-timeout-s).

Lines on stdout: `PHASE <name> <seconds since start>` as the mission goes, and one
`RESULT {json}` at the end (setpoints sent, send-call latency, the final distance to the goal).
SIGTERM and SIGINT end the run at once (MAVSDK's atexit hook then stops its mavsdk_server).

    scripts/mavsdk_offboard.py --connect udpout://127.0.0.1:14580 --rate 50 \
        --goal-north 0 --goal-east 24 --alt 5 --v-max 3 --duration 60
"""

import argparse
import asyncio
import json
import math
import signal
import socket
import sys
import time


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--connect",
        required=True,
        help="MAVSDK connection URL, e.g. udpout://127.0.0.1:14580 or udpin://0.0.0.0:14540",
    )
    p.add_argument("--rate", type=float, default=50.0, help="setpoint rate (Hz)")
    p.add_argument("--goal-north", type=float, required=True, help="goal, local NED north (m)")
    p.add_argument("--goal-east", type=float, required=True, help="goal, local NED east (m)")
    p.add_argument("--alt", type=float, default=5.0, help="mission altitude above origin (m)")
    p.add_argument("--v-max", type=float, default=3.0, help="horizontal speed limit (m/s)")
    p.add_argument("--climb-mps", type=float, default=1.5, help="climb speed limit (m/s)")
    p.add_argument("--gain", type=float, default=1.0, help="proportional gain (1/s)")
    p.add_argument("--prime-s", type=float, default=1.2, help="setpoints before offboard (s)")
    p.add_argument(
        "--duration", type=float, default=60.0, help="seconds from start until landing"
    )
    p.add_argument("--land-timeout-s", type=float, default=20.0)
    p.add_argument(
        "--grpc-port",
        type=int,
        default=0,
        help="port of the mavsdk_server MAVSDK starts (0: a free one)",
    )
    p.add_argument("--connect-timeout-s", type=float, default=30.0)
    return p.parse_args(argv)


def free_tcp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def clamp_norm(vx, vy, limit):
    n = math.hypot(vx, vy)
    if n > limit > 0:
        return vx * limit / n, vy * limit / n
    return vx, vy


def velocity_law(pos, goal_n, goal_e, alt, gain, v_max, climb_mps, climbed):
    """The setpoint (north, east, down in m/s) for a position (north, east, down in m).

    Before `climbed`, only the climb (as the bridge does); then the horizontal proportional law
    limited to v_max, while holding the altitude."""
    n, e, d = pos
    vd = max(-climb_mps, min(climb_mps, gain * (-alt - d)))
    if not climbed:
        return 0.0, 0.0, vd
    vn, ve = clamp_norm(gain * (goal_n - n), gain * (goal_e - e), v_max)
    return vn, ve, vd


def phase(name, t0):
    print(f"PHASE {name} {time.monotonic() - t0:.2f}", flush=True)


class GrpcMavsdk:
    """MAVSDK-Python up to 3.x (`mavsdk`), or `mavsdk-grpc`: a Python client of the
    `mavsdk_server` process it starts; every call is a gRPC request to that server."""

    def __init__(self, mod, grpc_port):
        from importlib import import_module

        self.VelocityNedYaw = import_module(mod.__name__ + ".offboard").VelocityNedYaw
        self.drone = mod.System(port=grpc_port or free_tcp_port())

    async def connect(self, url, timeout_s):
        await self.drone.connect(system_address=url)
        self.offboard = self.drone.offboard
        self.action = self.drone.action

        async def connected():
            async for s in self.drone.core.connection_state():
                if s.is_connected:
                    return

        await asyncio.wait_for(connected(), timeout_s)

    async def positions(self):
        async for pv in self.drone.telemetry.position_velocity_ned():
            yield pv.position

    async def in_air(self):
        async for inair in self.drone.telemetry.in_air():
            yield inair


class NativeMavsdk:
    """`mavsdk` 4.x: the native MAVSDK library in this process (ctypes); its asyncio API runs
    each call in a worker thread."""

    def __init__(self, mod):
        from mavsdk.asyncio import Configuration, ComponentType, Mavsdk
        from mavsdk.asyncio.plugins.action import ActionAsync
        from mavsdk.asyncio.plugins.offboard import OffboardAsync, VelocityNedYaw
        from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

        self.VelocityNedYaw = VelocityNedYaw
        self._plugins = (ActionAsync, OffboardAsync, TelemetryAsync)
        self.mavsdk = Mavsdk(
            Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        )

    async def connect(self, url, timeout_s):
        await self.mavsdk.add_any_connection(url)
        system = await self.mavsdk.first_autopilot(timeout_s=timeout_s)
        if system is None:
            raise TimeoutError(f"no autopilot on {url} within {timeout_s} s")
        action, offboard, telemetry = self._plugins
        self.action = action(system)
        self.offboard = offboard(system)
        self.telemetry = telemetry(system)

    async def positions(self):
        async for pv in self.telemetry.subscribe_position_velocity_ned():
            yield pv.position

    async def in_air(self):
        async for inair in self.telemetry.subscribe_in_air():
            yield inair


def open_mavsdk(grpc_port):
    """The MAVSDK installed here: `mavsdk_grpc`, `mavsdk` < 4 (both gRPC), or `mavsdk` >= 4."""
    import warnings

    # mavsdk 3.17 warns on import that the gRPC wrapper continues as mavsdk-grpc.
    warnings.filterwarnings("ignore", category=FutureWarning)
    try:
        import mavsdk_grpc as mod

        return GrpcMavsdk(mod, grpc_port), "mavsdk-grpc"
    except ImportError:
        import mavsdk as mod
    from importlib.metadata import version

    v = version("mavsdk")
    if int(v.split(".")[0]) >= 4:
        return NativeMavsdk(mod), f"mavsdk {v} (native)"
    return GrpcMavsdk(mod, grpc_port), f"mavsdk {v} (gRPC, mavsdk_server)"


async def run(a):
    t0 = time.monotonic()
    # Imported here so that `--help` and the unit tests work without MAVSDK installed.
    drone, flavour = open_mavsdk(a.grpc_port)
    print(f"MAVSDK {flavour}", flush=True)
    VelocityNedYaw = drone.VelocityNedYaw
    await drone.connect(a.connect, a.connect_timeout_s)
    phase("connected", t0)

    state = {"pos": None}
    first = asyncio.get_running_loop().create_future()

    async def watch_position():
        async for p in drone.positions():
            state["pos"] = (p.north_m, p.east_m, p.down_m)
            if not first.done():
                first.set_result(None)

    watcher = asyncio.create_task(watch_position())
    await asyncio.wait_for(first, a.connect_timeout_s)
    phase("position", t0)

    period = 1.0 / a.rate
    stats = {"sent": 0, "call_ms": []}
    mission = {"climbed": False, "stop": False}

    async def stream():
        loop = asyncio.get_running_loop()
        due = loop.time()
        while not mission["stop"]:
            pos = state["pos"]
            if not mission["climbed"] and abs(-a.alt - pos[2]) < 0.3:
                mission["climbed"] = True
                phase("climbed", t0)
            vn, ve, vd = velocity_law(
                pos, a.goal_north, a.goal_east, a.alt, a.gain, a.v_max, a.climb_mps,
                mission["climbed"],
            )
            c = time.perf_counter()
            await drone.offboard.set_velocity_ned(VelocityNedYaw(vn, ve, vd, 0.0))
            stats["call_ms"].append((time.perf_counter() - c) * 1000.0)
            stats["sent"] += 1
            due += period
            delay = due - loop.time()
            if delay < -period:  # fell more than a period behind: do not burst to catch up
                due = loop.time()
                delay = 0.0
            await asyncio.sleep(max(0.0, delay))

    streamer = asyncio.create_task(stream())
    await asyncio.sleep(a.prime_s)
    await drone.action.arm()
    phase("armed", t0)
    await drone.offboard.start()
    phase("offboard", t0)

    reached_at = None
    while time.monotonic() - t0 < a.duration:
        await asyncio.sleep(0.1)
        if streamer.done():
            streamer.result()  # re-raise what stopped the stream
        n, e, _ = state["pos"]
        if reached_at is None and math.hypot(a.goal_north - n, a.goal_east - e) < 0.5:
            reached_at = time.monotonic() - t0
            phase("goal", t0)

    n, e, d = state["pos"]
    final = {
        "distance_to_goal_m": math.hypot(a.goal_north - n, a.goal_east - e),
        "altitude_m": -d,
    }
    mission["stop"] = True
    await streamer
    phase("landing", t0)
    await drone.action.land()

    async def landed():
        async for inair in drone.in_air():
            if not inair:
                return

    try:
        await asyncio.wait_for(landed(), a.land_timeout_s)
        phase("landed", t0)
    except asyncio.TimeoutError:
        phase("land-timeout", t0)
    watcher.cancel()
    calls = sorted(stats["call_ms"])
    result = {
        "setpoints_sent": stats["sent"],
        "rate_hz": a.rate,
        "reached_goal_s": reached_at,
        "call_ms_p50": calls[len(calls) // 2] if calls else None,
        "call_ms_p99": calls[int(0.99 * (len(calls) - 1))] if calls else None,
        **final,
    }
    print("RESULT " + json.dumps(result), flush=True)


def main(argv=None):
    a = parse_args(argv)

    def stop(signum, _frame):
        # A normal exit, so that MAVSDK's atexit hook stops the mavsdk_server it started.
        sys.exit(128 + signum)

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    asyncio.run(run(a))


if __name__ == "__main__":
    main()
