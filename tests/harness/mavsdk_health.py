"""A MAVSDK-Python client run as its own process by tests/e2e/test_px4_clients.py: connect as
MAVSDK's examples do (``udpin://0.0.0.0:14540``, or the address given as argv[1]), print every
``telemetry.health()`` update and then ``HEALTH OK`` once global and local position, home
position and armable are all reported good (as on a PX4 SITL that is ready to fly)."""

import asyncio
import sys

from mavsdk import System


async def run(address: str) -> None:
    drone = System()
    await drone.connect(system_address=address)
    async for state in drone.core.connection_state():
        if state.is_connected:
            break
    async for h in drone.telemetry.health():
        print(h, flush=True)
        if (h.is_global_position_ok and h.is_local_position_ok and h.is_home_position_ok
                and h.is_armable):
            break
    print("HEALTH OK", flush=True)


if __name__ == "__main__":
    asyncio.run(run(sys.argv[1] if len(sys.argv) > 1 else "udpin://0.0.0.0:14540"))
