"""gcs bench in process: the CPU time of a process it reads from /proc grows with work."""

from __future__ import annotations

import os

from groundstation import bench


def test_cpu_seconds_of_this_process_grow():
    a = bench._cpu_seconds(os.getpid())
    sum(i * i for i in range(300000))
    assert bench._cpu_seconds(os.getpid()) > a
