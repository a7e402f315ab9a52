#!/usr/bin/env python3
"""MAVSDK-Python's plain offboard velocity example, flown against a PX4 (or `laei mock-px4`).

The flow of MAVSDK's `examples/offboard_velocity_ned.py`: connect, wait for the vehicle and its
health, arm, send one velocity setpoint, `offboard.start()` at once, fly velocity setpoints (climb,
then forward), `offboard.stop()`, land, and wait until PX4 is on the ground and disarmed.

Prints one JSON verdict line (and writes it to --verdict if given) with the height reached, the
distance flown, the flight modes seen and the landed/disarmed outcome; exits non-zero on failure.

Health: the example waits for global and home position; this waits for `health_all_ok` (those,
local position, the calibrations and `is_armable`, PX4's pre-arm bit in SYS_STATUS), so an ARM
sent before PX4's pre-arm checks pass (2 s after boot on PX4 SITL and the mock) is not a failure.
"""

import argparse
import asyncio
import json
import math
import socket
import sys
import time
import warnings

# mavsdk 3.17.4 warns that the gRPC wrapper is renamed mavsdk-grpc from 4.x on; pinned, it stays.
warnings.simplefilter("ignore", FutureWarning)

from mavsdk import System  # noqa: E402
from mavsdk.offboard import OffboardError, VelocityNedYaw  # noqa: E402


def free_tcp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Watch:
    """The latest telemetry, and every flight mode change, as the subscriptions deliver them."""

    def __init__(self):
        self.modes = []
        self.armed = None
        self.landed = None
        self.pos = None  # (north, east, down)
        self.max_up = 0.0
        self.max_dist = 0.0
        self.origin = None

    async def flight_mode(self, drone):
        async for m in drone.telemetry.flight_mode():
            name = str(m)
            if not self.modes or self.modes[-1] != name:
                self.modes.append(name)

    async def armed_state(self, drone):
        async for a in drone.telemetry.armed():
            self.armed = a

    async def landed_state(self, drone):
        async for s in drone.telemetry.landed_state():
            self.landed = str(s)

    async def position(self, drone):
        async for pv in drone.telemetry.position_velocity_ned():
            p = pv.position
            self.pos = (p.north_m, p.east_m, p.down_m)
            if self.origin is None:
                self.origin = self.pos
            up = self.origin[2] - p.down_m
            dist = math.hypot(p.north_m - self.origin[0], p.east_m - self.origin[1])
            self.max_up = max(self.max_up, up)
            self.max_dist = max(self.max_dist, dist)


async def wait_for(cond, timeout, what):
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            raise TimeoutError(f"timed out waiting for {what}")
        await asyncio.sleep(0.05)


async def run(args, verdict):
    drone = System(port=free_tcp_port())
    await drone.connect(system_address=f"udpin://0.0.0.0:{args.port}")

    async def connected():
        async for state in drone.core.connection_state():
            if state.is_connected:
                return

    await asyncio.wait_for(connected(), args.timeout)
    verdict["connected"] = True

    async def healthy():
        async for ok in drone.telemetry.health_all_ok():
            if ok:
                return

    await asyncio.wait_for(healthy(), args.timeout)
    verdict["health_all_ok"] = True

    w = Watch()
    tasks = [
        asyncio.ensure_future(f(drone))
        for f in (w.flight_mode, w.armed_state, w.landed_state, w.position)
    ]
    try:
        await wait_for(lambda: w.pos is not None and w.armed is not None, args.timeout, "telemetry")
        w.origin = w.pos

        await drone.action.arm()
        await drone.offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        try:
            await drone.offboard.start()
        except OffboardError as e:
            verdict["error"] = f"offboard.start: {e._result.result}"
            return
        verdict["offboard_started"] = True

        # MAVSDK's example: up at 2 m/s, then north at 2 m/s, then hold. PX4 spools up for 1 s
        # and ramps the takeoff over 3 s (MPC_SPOOLUP_TIME, MPC_TKO_RAMP_T), hence 6 s up.
        await drone.offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, -args.climb_speed, 0.0))
        await asyncio.sleep(args.climb_s)
        verdict["up_after_climb_m"] = round(w.origin[2] - w.pos[2], 2)
        north0 = w.pos[0]
        await drone.offboard.set_velocity_ned(VelocityNedYaw(2.0, 0.0, 0.0, 0.0))
        await asyncio.sleep(args.forward_s)
        verdict["forward_m"] = round(w.pos[0] - north0, 2)
        await drone.offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        await asyncio.sleep(1.0)
        await drone.offboard.stop()
        await drone.action.land()
        await wait_for(
            lambda: w.armed is False and w.landed == "ON_GROUND",
            args.timeout,
            "landed and disarmed",
        )
        verdict["landed"] = True
        verdict["disarmed"] = True
        verdict["ok"] = True
    finally:
        verdict["modes"] = w.modes
        verdict["max_up_m"] = round(w.max_up, 2)
        verdict["max_distance_m"] = round(w.max_dist, 2)
        verdict["landed_state"] = w.landed
        verdict["armed"] = w.armed
        for t in tasks:
            t.cancel()


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--port", type=int, required=True, help="UDP port PX4 streams to (udpin)")
    ap.add_argument("--verdict", help="also write the verdict JSON here")
    ap.add_argument("--timeout", type=float, default=60.0)
    ap.add_argument("--climb-speed", type=float, default=2.0)
    ap.add_argument("--climb-s", type=float, default=6.0)
    ap.add_argument("--forward-s", type=float, default=4.0)
    args = ap.parse_args()
    verdict = {"ok": False}
    try:
        asyncio.run(asyncio.wait_for(run(args, verdict), args.timeout * 3))
    except BaseException as e:  # noqa: BLE001 - the verdict says what failed
        verdict["ok"] = False
        verdict.setdefault("error", f"{type(e).__name__}: {e}")
    line = json.dumps(verdict)
    print(line, flush=True)
    if args.verdict:
        with open(args.verdict, "w") as f:
            f.write(line + "\n")
    sys.exit(0 if verdict.get("ok") else 1)


if __name__ == "__main__":
    main()
