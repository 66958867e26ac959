"""Several robots stepped at once from Python threads: the compiled core releases the GIL inside
``plant.step_n``, so threads step separate plants in parallel.

Run: python benchmarks/bench_threads.py [--seconds 3] [--threads 1 2 4]

Each thread owns a plant (SEA actuators, midpoint, dt = 0.5 ms) standing on flat ground and
steps it under a held standing command in calls of ``--substeps`` steps (200: a batch of a sweep;
2: one control tick at 1 kHz), restarting from the standing state every 0.1 s of simulated time so
that every call steps the same standing case. Reported: the aggregate plant steps per second of
all threads and its ratio to one thread; the Python reference on the same case for scale (it holds
the GIL, so it cannot scale). On a machine with C cores the ideal scaling is min(threads, C).
"""

from __future__ import annotations

import argparse
import os
import threading
import time

from atrias_pin.control import StandingController
from atrias_pin.interface import Measurement
from atrias_pin.model import load_robot, standing_configuration
from atrias_pin.sim import Plant, load_sim_params, make_actuators


def standing_case(robot, backend):
    """(plant, standing state after 0.5 s under the standing controller, the last command)."""
    plant = Plant(robot, load_sim_params(), actuators=make_actuators(robot, "sea"), backend=backend)
    st = plant.initial_state(standing_configuration(robot))
    ctrl = StandingController()
    ctrl.reset(Measurement(0.0, plant.encoders(st)))
    for _ in range(500):
        cmd = ctrl.step(Measurement(st.time, plant.encoders(st)))
        plant.step_n(st, cmd, 2)
    return plant, st, cmd


def run(robot, threads: int, seconds: float, substeps: int, backend: str = "compiled"):
    """(aggregate plant steps per second, CPU seconds per wall second) of ``threads`` threads, each
    stepping its own plant. The second number is the parallelism reached: up to the number of
    threads with the GIL released and free cores, at most about 1 with the GIL held."""
    cases = [standing_case(robot, backend) for _ in range(threads)]
    counts = [0] * threads
    cpu = [0.0] * threads
    start = threading.Barrier(threads + 1)
    stop = threading.Event()
    restart = max(1, 200 // substeps)  # calls per 0.1 s of simulated time

    def work(k):
        plant, s0, cmd = cases[k]
        start.wait()
        c0 = time.thread_time()
        while not stop.is_set():
            st = s0.copy()
            for _ in range(restart):
                plant.step_n(st, cmd, substeps)
            counts[k] += restart * substeps
        cpu[k] = time.thread_time() - c0

    pool = [threading.Thread(target=work, args=(k,)) for k in range(threads)]
    for t in pool:
        t.start()
    start.wait()
    t0 = time.perf_counter()
    time.sleep(seconds)
    stop.set()
    for t in pool:
        t.join()
    wall = time.perf_counter() - t0
    return sum(counts) / wall, sum(cpu) / wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="wall seconds per case")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2, 4])
    args = ap.parse_args()
    robot = load_robot()
    print(f"{os.cpu_count()} cores; load average before: {os.getloadavg()[0]:.2f}")
    print("| backend | steps per call | threads | plant steps/s (all threads) | scaling | "
          "CPU s per wall s | load |")
    print("|---|---|---|---|---|---|---|")
    for backend, substeps in (("compiled", 200), ("compiled", 2), ("python", 200)):
        base = None
        for k in args.threads:
            rate, parallel = run(robot, k, args.seconds, substeps, backend)
            base = base or rate
            print(f"| {backend} | {substeps} | {k} | {rate:.0f} | {rate / base:.2f} | "
                  f"{parallel:.2f} | {os.getloadavg()[0]:.1f} |", flush=True)
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
