"""Several robots stepped at once: from one call of ``atrias_pin.sim.step_plants`` (the core's worker
pool) and from Python threads (the compiled core releases the GIL inside ``plant.step_n``, so
threads step separate plants in parallel).

Run: python benchmarks/bench_threads.py [--seconds 3] [--threads 1 2 4] [--plants 4]

``step_plants`` (first table): ``--plants`` plants (SEA, midpoint, dt = 0.5 ms) standing on flat
ground, all advanced by one call of ``step_plants(plants, states, commands, n, threads=k)`` per
batch of n steps (200: a sweep's batch; 2: one control tick at 1 kHz), restarting from the standing
states every 0.1 s of simulated time; the aggregate plant steps per second for each k and its ratio
to k = 1 in the same run, with the load average when each row ended.

Python threads (second table): each thread owns a plant (SEA actuators, midpoint, dt = 0.5 ms) standing on flat ground and
steps it under a held standing command in calls of ``--substeps`` steps (200: a batch of a sweep;
2: one control tick at 1 kHz), restarting from the standing state every 0.1 s of simulated time so
that every call steps the same standing case. Reported: the aggregate plant steps per second of
all threads and its ratio to one thread; the Python reference on the same case for scale (it holds
the GIL, so it cannot scale). On a machine with C free cores the ideal scaling is
min(threads, C); "CPU s per wall s" is the parallelism reached (other work on the machine takes
cores too). The last line checks the GIL directly: a Python loop in the main thread while another
thread is inside one long ``step_n``, against the same while the thread is in a C call that holds
the GIL.
"""

from __future__ import annotations

import argparse
import os
import threading
import time

from atrias_pin.control import StandingController
from atrias_pin.interface import Measurement
from atrias_pin.model import load_robot, standing_configuration
from atrias_pin.sim import Plant, load_sim_params, make_actuators, step_plants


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


def run_batch(robot, plants: int, threads: int, seconds: float, substeps: int) -> float:
    """Aggregate plant steps per second of ``step_plants`` over ``plants`` standing plants with
    ``threads`` threads, calls of ``substeps`` steps, for about ``seconds`` of wall time."""
    cases = [standing_case(robot, "compiled") for _ in range(plants)]
    ps = [c[0] for c in cases]
    cmds = [c[2] for c in cases]
    restart = max(1, 200 // substeps)  # calls per 0.1 s of simulated time
    steps = 0
    wall = 0.0
    while wall < seconds:
        states = [c[1].copy() for c in cases]
        t0 = time.perf_counter()
        for _ in range(restart):
            step_plants(ps, states, cmds, substeps, threads=threads)
        wall += time.perf_counter() - t0
        steps += restart * substeps * plants
    return steps / wall


def _main_thread_speed(call) -> float:
    """A Python loop's speed in the main thread while another thread runs ``call()``, over the
    same loop's speed alone for as long."""
    done = threading.Event()

    def work():
        call()
        done.set()

    worker = threading.Thread(target=work)
    count = 0
    t0 = time.perf_counter()
    worker.start()
    while not done.is_set():
        count += 1
    wall = time.perf_counter() - t0
    worker.join()
    ended = threading.Event()  # the same loop alone, for as long (a timer ends it)
    threading.Timer(wall, ended.set).start()
    alone = 0
    while not ended.is_set():
        alone += 1
    return count / alone


def gil_check(robot, steps: int = 20000) -> tuple[float, float]:
    """(main-thread speed during one compiled ``step_n`` of ``steps`` steps in another thread, the
    same during a C call of similar length that holds the GIL (the builtin ``sum`` over a range)),
    each over the main thread's speed alone: with the GIL released the first is about 1 with a free
    core (1/2 when the two threads share one), with the GIL held about 0 like the second."""
    plant, s0, cmd = standing_case(robot, "compiled")
    t0 = time.perf_counter()
    plant.step_n(s0.copy(), cmd, steps)
    length = time.perf_counter() - t0
    t0 = time.perf_counter()
    sum(range(1_000_000))
    n = int(1_000_000 * length / (time.perf_counter() - t0))
    return (_main_thread_speed(lambda: plant.step_n(s0.copy(), cmd, steps)),
            _main_thread_speed(lambda: sum(range(n))))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="wall seconds per case")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2, 4])
    ap.add_argument("--plants", type=int, default=4, help="plants per step_plants call")
    args = ap.parse_args()
    robot = load_robot()
    print(f"{os.cpu_count()} cores; load average before: {os.getloadavg()[0]:.2f}")
    print(f"step_plants: {args.plants} plants (SEA, midpoint, 0.5 ms) per call")
    print("| steps per call | threads | plant steps/s (all plants) | scaling | load |")
    print("|---|---|---|---|---|")
    for substeps in (200, 2):
        base = None
        for k in args.threads:
            rate = run_batch(robot, args.plants, k, args.seconds, substeps)
            base = base or rate
            print(f"| {substeps} | {k} | {rate:.0f} | {rate / base:.2f} | {os.getloadavg()[0]:.1f} |",
                  flush=True)
    print()
    print("Python threads, each stepping its own plant with plant.step_n:")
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
    released, held = gil_check(robot)
    print()
    print("main-thread Python speed while another thread is inside one call, over its speed alone:")
    print(f"compiled step_n (20000 steps): {released:.2f}; a C call holding the GIL for as long: "
          f"{held:.2f}")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
