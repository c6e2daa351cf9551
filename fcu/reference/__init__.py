"""References for the controller, as pure functions and small records: paths r_d(rho)
(path.py: the parametric PTH_ family; spline.py: waypoint splines), speed assignments and yaw
references with the navigator's modifiers (profiles.py: v_s, psi_d, SpeedScale), the
composed reference the controller evaluates (reference.py), the flight modes' legs and their
joins (legs.py) and the flyability check of a path
with its speed profile (flyability.py). No I/O.
"""
