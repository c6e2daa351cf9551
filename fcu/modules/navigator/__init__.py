"""The navigator module: mode -> reference (navigator.py), waypoint missions as splines
(mission.py), the parameter path and its checks (param_path.py)."""

from .navigator import LAND_TOUCH_M, Navigator

__all__ = ["LAND_TOUCH_M", "Navigator"]
