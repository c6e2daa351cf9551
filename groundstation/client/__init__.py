"""The ground station's MAVLink client library: one vehicle's link and its parameter and
command protocols (vehicle.py), the mission protocol (mission.py), scenario upload (upload.py)."""
