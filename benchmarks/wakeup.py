"""What a round trip through a pipe to another process costs on this machine: the parent sends, a worker
busies itself for a step's time and answers, as an async vector env's worker does. The worker waits for its
next command by blocking (Gymnasium's worker) or by polling first (``mjfrontal.envs.vector.polling_worker``),
on the other core or on the parent's own. On a virtual machine a halted core can take a millisecond to wake.

    python benchmarks/wakeup.py [--trips 2000]
"""
import argparse
import multiprocessing as mp
import os
import time

from mjfrontal.envs.vector import POLL_SECONDS, _PollingPipe


def _busy(seconds: float) -> None:
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


def _worker(pipe, step: float, poll: bool, core: int) -> None:
    os.sched_setaffinity(0, {core})
    waiting = _PollingPipe(pipe, POLL_SECONDS) if poll else pipe
    while (message := waiting.recv()) is not None:
        _busy(step)
        pipe.send(message)


def round_trip(step: float, poll: bool, core: int, trips: int) -> float:
    """Seconds per round trip beyond the worker's ``step`` of work."""
    parent, child = mp.Pipe()
    worker = mp.get_context("spawn").Process(target=_worker, args=(child, step, poll, core))
    worker.start()
    parent.send(0)
    parent.recv()
    t = time.perf_counter()
    for i in range(trips):
        parent.send(i)
        parent.recv()
    spent = (time.perf_counter() - t) / trips - step
    parent.send(None)
    worker.join()
    return spent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trips", type=int, default=2000, help="round trips per row")
    args = parser.parse_args()
    cores = sorted(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cores[0]})
    print(f"parent on core {cores[0]}; load average before {', '.join(f'{x:.1f}' for x in os.getloadavg())}")
    print(f"{'worker':40s} {'step':>8s} {'overhead per trip':>18s}")
    for core in dict.fromkeys((cores[-1], cores[0])):
        for poll in (False, True):
            for step in (0.0005, 0.002):
                name = f"core {core}, {'polling' if poll else 'blocking'}"
                print(f"{name:40s} {1e3 * step:6.1f} ms {1e6 * round_trip(step, poll, core, args.trips):15.0f} us")


if __name__ == "__main__":
    main()
