"""The running controller's cost: per-tick wall time (p50, p99, max) by phase, and the closed-loop
real-time factor, on this machine.

Run: python benchmarks/bench_controller.py [--seconds 10] [--solver kkt|qp] [--tick compiled|python]

The paper's running controller (``RunningController``, mode ``run``) runs on flat ground from the
flying start (the policy's apex at 1.5 m/s) on the SEA plant at 300 N m with sensor noise, driven
from a Python loop over ``atrias_pin.sim.Simulator``. Times are ``time.perf_counter`` around
``controller.step`` (the controller alone) and around the whole tick (controller + plant).

The last line times a fixed pure-Python workload of about the controller's median cost the same
way, as many times: its p99 / p50 is the machine's own jitter (scheduling, caches, a shared
VM), which the controller's p99 cannot beat. On the 2-core machine of docs/performance.md it is
about 2.3, so a p99 of 200 us there needs a median near 85 us.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from atrias_pin.control import RunningController, load_control_params
from atrias_pin.model import load_robot, running_start
from atrias_pin.sim import Simulator


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated seconds")
    ap.add_argument("--solver", choices=("kkt", "qp"), default="kkt",
                    help="torque distribution: the nine-case closed form or the ProxSuite QP")
    ap.add_argument("--tick", choices=("compiled", "python"), default="compiled",
                    help="the controller's whole tick in the compiled core (when supported; the "
                         "default) or in Python (its kernels compiled)")
    args = ap.parse_args()
    robot = load_robot()
    params = load_control_params().with_(distribution={"solver": args.solver})
    start = running_start(robot)
    sim = Simulator(robot, "flat", actuators="sea", torque_limit="paper-300",
                    initial_configuration=start.q, initial_velocity=start.v, duration=args.seconds)
    ctrl = RunningController(robot, params, mode="run", torque_limit=300.0, start="running",
                             compiled_tick=args.tick == "compiled")
    ctrl.reset(sim.measurement())
    ticks, stance, tick_wall = [], [], []
    t_all = time.perf_counter()
    while not sim.done:
        t0 = time.perf_counter()
        m = sim.measurement()
        t1 = time.perf_counter()
        cmd = ctrl.step(m)
        t2 = time.perf_counter()
        sim.step(cmd)
        t3 = time.perf_counter()
        ticks.append(t2 - t1)
        tick_wall.append(t3 - t0)
        stance.append(ctrl.contacts[ctrl.primary].in_stance)
    wall = time.perf_counter() - t_all
    us = np.array(ticks) * 1e6
    st = np.array(stance)
    print(f"running controller ({args.solver}, backend {ctrl.backend}), flat ground, SEA 300 N m, {sim.time:.2f} s simulated "
          f"({sim.status}), {len(us)} ticks")
    print(f"{'ticks':>14} | {'n':>6} | {'p50 (us)':>9} | {'p99 (us)':>9} | {'max (us)':>9}")
    for name, sel in (("all", np.ones(len(us), bool)), ("primary stance", st), ("flight/swing", ~st)):
        x = us[sel]
        if len(x):
            print(f"{name:>14} | {len(x):6d} | {np.percentile(x, 50):9.0f} | {np.percentile(x, 99):9.0f} | "
                  f"{x.max():9.0f}")
    print(f"closed loop: {sim.time / wall:.2f} x real time (controller {np.sum(ticks):.2f} s, "
          f"plant and simulator {np.sum(tick_wall) - np.sum(ticks):.2f} s of {wall:.2f} s wall)")
    base = jitter_baseline(float(np.percentile(us, 50)), len(us))
    print(f"machine jitter: a fixed workload of p50 {np.percentile(base, 50):.0f} us has p99 "
          f"{np.percentile(base, 99):.0f} us (p99 / p50 = {np.percentile(base, 99) / np.percentile(base, 50):.2f}; "
          f"the controller's: {np.percentile(us, 99) / np.percentile(us, 50):.2f})")


def jitter_baseline(target_us: float, n: int) -> np.ndarray:
    """Wall times (us) of ``n`` runs of a fixed pure-Python loop sized to ``target_us``."""
    def work(k: int) -> float:
        s = 0.0
        for i in range(k):
            s += i * 0.5
        return s

    t = time.perf_counter()
    work(10000)
    k = max(1, int(10000 * target_us * 1e-6 / (time.perf_counter() - t)))
    out = np.empty(n)
    for i in range(n):
        t = time.perf_counter()
        work(k)
        out[i] = (time.perf_counter() - t) * 1e6
    return out


if __name__ == "__main__":
    main()
