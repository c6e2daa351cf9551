"""Offline analysis: the closed loop in one process (simulate.py), the continuous-time reference
(reference.py), the telemetry table (telemetry.py: CSV, errors, the summary), the paper's
figures (figures.py) and the outputs every flight writes (outputs.py)."""
