"""What the processes ask of the operating system: command-line value types (argtypes.py),
atomic files (atomic.py), CPU pinning, real-time priority and the garbage collector
(scheduling.py)."""
