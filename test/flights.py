"""Flights through the node graph for the tests: ``stewart-lm`` commands in subprocesses, several side by side,
each on a ROS domain of its own (``domains.spare``), as many at a time as there are cores."""

from __future__ import annotations

import os
import queue
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import domains


def run_cli(*args: str, domain: int | None = None, timeout: float = 600.0) -> subprocess.CompletedProcess:
    """``python -m stewart_lm.cli ARGS`` (on ``domain``, else this process's); its output captured."""
    env = dict(os.environ) if domain is None else dict(os.environ, ROS_DOMAIN_ID=str(domain))
    return subprocess.run([sys.executable, "-m", "stewart_lm.cli", *args], capture_output=True, text=True,
                          timeout=timeout, env=env)


def fly(commands: dict, jobs: int | None = None) -> dict:
    """Run every ``stewart-lm`` command of ``commands`` (key -> its arguments), ``jobs`` at a time (default: the
    cores, or one in a pytest-xdist worker: the other workers have the other cores), each on a domain no other
    running one has; key -> CompletedProcess."""
    default = 1 if os.environ.get("PYTEST_XDIST_WORKER") else os.cpu_count() or 1
    jobs = min(jobs or default, len(commands))
    free: queue.Queue = queue.Queue()
    for domain in domains.spare(jobs):
        free.put(domain)

    def one(args):
        domain = free.get()
        try:
            return run_cli(*args, domain=domain)
        finally:
            free.put(domain)

    with ThreadPoolExecutor(max_workers=jobs) as pool:
        futures = {key: pool.submit(one, args) for key, args in commands.items()}
        return {key: future.result() for key, future in futures.items()}
