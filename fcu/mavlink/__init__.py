"""MAVLink infrastructure, a library for the firmware, the plant and the ground station: the
UDP endpoint (link.py), message signing (signing.py), the plant link's messages and their lean
codec (plant_messages.py), PX4 modes (px4_modes.py), mission items (mission_item.py), the
QGroundControl .params format (params_file.py) and text/float32 helpers (text.py)."""
