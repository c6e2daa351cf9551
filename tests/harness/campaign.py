"""What the campaign tests share: spec files, the result table as read back, and a real Dask
cluster (a ``dask scheduler`` and ``dask worker`` processes on 127.0.0.1, free ports) that a
test starts and always stops."""

from __future__ import annotations

import csv
import os
import signal
import socket
import subprocess
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from tests.harness.stack import PY, ROOT, env

DASK = [PY, "-m", "dask"]


def write_spec(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    f = tmp_path / name
    f.write_text(text)
    return f


def table(out: Path, drop: tuple[str, ...] = ("wall_s",)) -> list[dict[str, str]]:
    """DIR/runs.csv as rows of strings, without the columns ``drop`` (wall_s differs from run
    to run)."""
    with open(out / "runs.csv", newline="") as f:
        return [{k: v for k, v in r.items() if k not in drop} for r in csv.DictReader(f)]


def stored_lines(out: Path) -> list[bytes]:
    """The lines of DIR/rows.jsonl (the rows stored as they finished)."""
    p = out / "rows.jsonl"
    return p.read_bytes().splitlines() if p.exists() else []


def free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _accepts(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(0.5)
        return s.connect_ex(("127.0.0.1", port)) == 0


@dataclass
class Cluster:
    """A running Dask cluster: its scheduler's address and the worker processes (each
    ``dask worker`` in its own process group, nanny and worker)."""

    address: str
    scheduler: subprocess.Popen
    workers: list[subprocess.Popen] = field(default_factory=list)

    def kill_worker(self, i: int) -> None:
        """SIGKILL worker i's whole process group (its nanny cannot restart it)."""
        os.killpg(self.workers[i].pid, signal.SIGKILL)
        self.workers[i].wait(10)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)
        except ProcessLookupError:
            pass


@contextmanager
def dask_cluster(tmp_path: Path, workers: int = 2, timeout: float = 60.0) -> Iterator[Cluster]:
    """``dask scheduler`` on a free port of 127.0.0.1 and ``workers`` ``dask worker``
    processes (one thread each) connected to it, waited for; stopped at the end."""
    port = free_tcp_port()
    address = f"tcp://127.0.0.1:{port}"
    common = dict(cwd=ROOT, env=env(), stdin=subprocess.DEVNULL, start_new_session=True)
    log = open(tmp_path / "dask.log", "ab")
    sched = subprocess.Popen([*DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                              "--no-dashboard"], stdout=log, stderr=log,
                             **common)
    cluster = Cluster(address, sched)
    try:
        deadline = time.monotonic() + timeout
        while not _accepts(port):
            assert sched.poll() is None, (tmp_path / "dask.log").read_text()
            assert time.monotonic() < deadline, "the dask scheduler did not start"
            time.sleep(0.2)
        for i in range(workers):
            cluster.workers.append(subprocess.Popen(
                [*DASK, "worker", address, "--host", "127.0.0.1", "--nthreads", "1",
                 "--nworkers", "1", "--no-dashboard", "--name", f"w{i}"], stdout=log,
                stderr=log, **common))
        _wait_workers(address, workers, deadline)
        yield cluster
    finally:
        for w in cluster.workers:
            _stop(w)
        _stop(sched)
        log.close()


def _wait_workers(address: str, n: int, deadline: float) -> None:
    from distributed import Client

    with Client(address, timeout="30s") as c:
        while len(c.scheduler_info()["workers"]) < n:
            assert time.monotonic() < deadline, "the dask workers did not connect"
            time.sleep(0.2)
