"""A MAVSDK-Python client run as its own process by tests/e2e/test_mavsdk_flights.py, written as
MAVSDK's examples are (none of them returns to launch): connect on ``udpin://0.0.0.0:14540``
(or argv[1]), set RTL_RETURN_ALT and RTL_DESCEND_ALT to 6 m, arm, take off, fly 15 m north
with ``goto_location``, then ``action.return_to_launch()`` and wait until the vehicle has
landed and disarmed. It prints each step, the flight modes it sees and ``-- Landed,
disarmed`` at the end."""

import asyncio
import sys

from mavsdk import System


async def first(updates, cond=lambda x: True):
    """The first of a MAVSDK telemetry stream's updates for which ``cond`` holds."""
    async for x in updates:
        if cond(x):
            return x


async def print_flight_mode(drone: System) -> None:
    previous = None
    async for mode in drone.telemetry.flight_mode():
        if mode != previous:
            print(f"Flight mode: {mode}", flush=True)
            previous = mode


async def run(address: str) -> None:
    drone = System()
    await drone.connect(system_address=address)
    await first(drone.core.connection_state(), lambda s: s.is_connected)
    print("-- Connected to drone!", flush=True)
    await first(drone.telemetry.health(),
                lambda h: h.is_global_position_ok and h.is_home_position_ok)
    home = await first(drone.telemetry.home())
    modes = asyncio.ensure_future(print_flight_mode(drone))

    # a return at 6 m, descending from there (as a user sets them before flying)
    await drone.param.set_param_float("RTL_RETURN_ALT", 6.0)
    await drone.param.set_param_float("RTL_DESCEND_ALT", 6.0)
    print("-- Arming", flush=True)
    await drone.action.arm()
    print("-- Taking off", flush=True)
    await drone.action.takeoff()
    await first(drone.telemetry.position(), lambda p: p.relative_altitude_m > 2.0)

    lat = home.latitude_deg + 15.0 / 111_320.0  # 15 m north
    print("-- Going 15 m north", flush=True)
    await drone.action.goto_location(lat, home.longitude_deg, home.absolute_altitude_m + 4.0,
                                     0.0)
    await first(drone.telemetry.position(),
                lambda p: abs(p.latitude_deg - lat) * 111_320.0 < 1.0)

    print("-- Returning to launch", flush=True)
    await drone.action.return_to_launch()
    await first(drone.telemetry.armed(), lambda armed: not armed)
    pos = await first(drone.telemetry.position())
    north = (pos.latitude_deg - home.latitude_deg) * 111_320.0
    print(f"-- Landed, disarmed, {north:.2f} m north of home, "
          f"{pos.relative_altitude_m:.2f} m above it", flush=True)
    modes.cancel()


if __name__ == "__main__":
    asyncio.run(run(sys.argv[1] if len(sys.argv) > 1 else "udpin://0.0.0.0:14540"))
