"""A worker for Gymnasium's async vector env that polls its pipe for a moment before it sleeps.

On a virtual machine a core that goes idle halts, and waking it for the next command can cost a millisecond,
several billboard steps (docs/benchmarks.md). Each step of Gymnasium's async vector env is a round trip to
every worker, so a worker that slept between steps pays that each step. This worker runs Gymnasium's own loop
unchanged; it only waits for each command by polling the pipe for up to :data:`POLL_SECONDS` (yielding the
core to any other process that wants it) before it blocks, so that a worker stepped again soon is still
awake::

    gym.make_vec("mjfrontal/FrontalShot-v1", num_envs=2, vectorization_mode="async",
                 vector_kwargs={"worker": polling_worker})

The episodes are those of Gymnasium's worker, bit for bit; only the waiting differs.
"""
from __future__ import annotations

import os
import time
from multiprocessing.connection import Connection
from typing import Any

from gymnasium.vector.async_vector_env import _async_worker

POLL_SECONDS = 0.005  # how long a worker polls for its next command before it sleeps


class _PollingPipe:
    """A worker's end of its pipe whose ``recv`` polls before it blocks."""

    def __init__(self, pipe: Connection, seconds: float):
        self._pipe, self._seconds = pipe, seconds

    def recv(self) -> Any:
        end = time.perf_counter() + self._seconds
        while not self._pipe.poll() and time.perf_counter() < end:
            os.sched_yield()
        return self._pipe.recv()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._pipe, name)


def polling_worker(index, env_fn, pipe, parent_pipe, shared_memory, error_queue, autoreset_mode, semaphore) -> None:
    """Gymnasium's async worker (its signature, for ``vector_kwargs={"worker": polling_worker}``), waiting for
    each command by polling first."""
    polling: Any = _PollingPipe(pipe, POLL_SECONDS)  # the loop only receives, sends and closes through it
    _async_worker(index, env_fn, polling, parent_pipe, shared_memory, error_queue, autoreset_mode, semaphore)
