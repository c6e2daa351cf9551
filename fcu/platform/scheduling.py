"""How the firmware and plant processes ask the OS to run them: CPU pinning, real-time
priority, timer slack and the garbage collector. Linux; each call is best effort and says
what it could not do instead of failing (a shared machine may refuse real-time priority).

Why (measured on this machine, docs/performance.md):

- a lockstep pair (fcu and sim-bridge) never computes at the same time: on one CPU each
  wake-up is a plain context switch, several times cheaper than waking an idle CPU;
- select()/sleep wake-ups are late by the timer slack (50 us by default) plus the scheduler's
  latency: a real-time loop sets the slack to 1 ns and may ask for SCHED_FIFO, as PX4's POSIX
  build does for its work queues;
- a full collection of the cyclic garbage collector scans every live object (about 10 ms for
  the firmware): the objects alive when the loop starts are frozen out of it (gc.freeze).
"""

from __future__ import annotations

import argparse
import ctypes
import gc
import os

from fcu.platform.argtypes import cpu, int_range

PR_SET_TIMERSLACK = 29  # prctl(2)


def pin_to_cpu(index: int | None) -> None:
    """Run this process on CPU ``index`` only (None: leave the affinity alone)."""
    if index is not None:
        os.sched_setaffinity(0, {index})


def set_timer_slack(ns: int = 1) -> bool:
    """Timer slack of this thread [ns] (how late the kernel may fire its timers); False if the
    call is not available."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_TIMERSLACK, int(ns), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def set_realtime_priority(priority: int) -> str | None:
    """SCHED_FIFO at ``priority`` (1..99; 0 leaves the policy alone). Returns a warning when the
    OS refuses (no permission), None on success."""
    if priority <= 0:
        return None
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as e:
        return f"real-time priority {priority} refused ({e}); running at normal priority"
    return None


def freeze_garbage() -> None:
    """Move every object alive now out of the cyclic collector's reach (gc.freeze), so that a
    full collection during the loop scans only what the loop itself created."""
    gc.collect()
    gc.freeze()


def add_scheduling_options(ap: argparse.ArgumentParser) -> None:
    """``--cpu`` and ``--rt-priority``, shared by ``fcu`` and ``sim-bridge``."""
    ap.add_argument("--cpu", type=cpu("--cpu"), default=None, metavar="N",
                    help="run on CPU N only (gcs sitl pins a lockstep vehicle's firmware and "
                         "plant to one CPU)")
    ap.add_argument("--rt-priority", type=int_range("--rt-priority", 0, 99), default=0,
                    metavar="P", help="real time: run at SCHED_FIFO priority P when the OS "
                    "allows it (default 0 = normal priority)")


def apply_scheduling(cpu_index: int | None, rt_priority: int, realtime: bool) -> list[str]:
    """Pin, freeze the garbage present at start-up, and in real time set a 1 ns timer slack and
    the requested priority. Returns warnings for what the OS refused."""
    pin_to_cpu(cpu_index)
    freeze_garbage()
    warnings = []
    if realtime:
        set_timer_slack(1)
        w = set_realtime_priority(rt_priority)
        if w:
            warnings.append(w)
    return warnings
