"""The firmware's MAVLink module: the ground-station links (links.py), COMMAND_LONG dispatch
(commands.py), telemetry streams (streams.py), the parameter and mission protocol servers
(param_server.py, mission_server.py) and the missions' link to the navigator (missions.py)."""
