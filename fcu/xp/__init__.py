"""The two array namespaces the control law, its references and the plant are written against.

Every function of fcu/control, fcu/reference (the parametric path and the speed and yaw
profiles) and sim_bridge/plant.py that needs an elementary function takes it from a namespace
``xp`` (a keyword argument, default ``SCALAR``), and writes its guards without branching on
values (``xp.guard`` clips a value and says whether it did, ``xp.maximum``/``xp.minimum``,
booleans times bit values for flags). So the same source runs

- on Python floats with ``SCALAR``: ``math``'s functions themselves, no wrapper, and clips
  that compare as the firmware's branches did (``x < lo``, ``x > hi``), so the firmware's step
  costs what it did (``gcs bench``: control_step_us) and its results stay bit for bit what they
  were (tests/e2e/test_sitl.py pins them);
- on numpy arrays over a batch of vehicles with ``ARRAY`` (groundstation.analysis.batch):
  numpy's ufuncs, except that a Python float argument (a value every vehicle of the batch
  shares) still goes to ``math``, so what is shared is computed exactly as one vehicle alone
  computes it.

numpy's float64 sin, cos and sqrt agree with the C library's bit for bit on the machines measured
(docs/performance.md); its tan, exp, arcsin, arctan, arctan2 and tanh are SIMD implementations
that differ from the C library's in the last bit for a fraction of arguments. A batched flight
therefore agrees with the same flight alone to rounding (tests/unit/test_batch.py holds every
metric within 1e-9 relative), not always bit for bit.
"""

from __future__ import annotations

from types import ModuleType

from fcu.xp import array as ARRAY
from fcu.xp import scalar as SCALAR

#: what a function's ``xp`` argument is: one of the two modules (a module, not an object:
#: ``xp.sin`` is then as quick as ``math.sin``)
Namespace = ModuleType

__all__ = ["ARRAY", "SCALAR", "Namespace"]
