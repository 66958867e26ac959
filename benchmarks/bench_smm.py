"""Benchmark of the spring-mass-model layer: strides per second and the time of one synthesis.

Run:  python benchmarks/bench_smm.py [--n 20000] [--repeat 3]

Targets on the 2-core development machine (the issue): >= 5,000 strides/s batched, one synthesis <= 1 s.
Each row reports the best of ``--repeat`` runs (wall clock, time.perf_counter).
"""

from __future__ import annotations

import argparse
import math
import platform
import time

import numpy as np

from atrias_pin.smm import (
    PAPER_PARAMS,
    PAPER_POLICY,
    apex_deadbeat_policy,
    deadbeat_policy,
    stride,
    stride_batch,
)

Y0, V0 = 1.057112, 1.5


def best_of(fn, repeat):
    times = []
    out = None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20000, help="strides per batch")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    n, rep = args.n, args.repeat
    rng = np.random.default_rng(0)
    grounds = rng.uniform(-0.1, 0.04, n)
    angles = rng.uniform(math.radians(72), math.radians(82), n)

    rows = []

    def batch(label, **kw):
        t, r = best_of(lambda: stride_batch(PAPER_PARAMS, Y0, V0, grounds, **kw), rep)
        ok = float(np.mean(r.ok))
        rows.append((label, f"{n / t:,.0f} strides/s", f"{t:.3f} s for {n} ({ok:.0%} reach apex)"))

    batch("batched, PAPER_POLICY, conserved", policy=PAPER_POLICY)
    batch("batched, PAPER_POLICY, ground", policy=PAPER_POLICY, energy_reference="ground")
    batch("batched, fixed angles, conserved", touchdown_angle=angles)
    batch("batched, fixed angles, ground", touchdown_angle=angles, energy_reference="ground")

    m = 200
    t, _ = best_of(lambda: [stride(PAPER_PARAMS, Y0, V0, h, PAPER_POLICY) for h in grounds[:m]], rep)
    rows.append(("exact stride (DOP853, 1e-12), one at a time", f"{m / t:,.0f} strides/s", f"{t:.3f} s for {m}"))

    syn = []
    for label, fn in [
        ("deadbeat_policy, conserved, (-0.3, 0.1) m, 41 nodes",
         lambda: deadbeat_policy(PAPER_PARAMS, Y0, V0, (-0.3, 0.1), "conserved")),
        ("deadbeat_policy, ground, (-0.3, 0.1) m, 41 nodes",
         lambda: deadbeat_policy(PAPER_PARAMS, Y0, V0, (-0.3, 0.1), "ground")),
        ("apex_deadbeat_policy, apex (0.95, 1.2) m, 41 nodes",
         lambda: apex_deadbeat_policy(PAPER_PARAMS, Y0, V0, (0.95, 1.2))),
    ]:
        t, pol = best_of(fn, rep)
        syn.append((label, f"{t:.3f} s", f"{pol.node_times.size} nodes kept, fit residual {pol.fit_residual:.1e} rad"))

    print(f"# bench_smm  (python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}, "
          f"best of {rep})")
    print()
    print("| strides | rate | detail |")
    print("|---|---|---|")
    for r in rows:
        print("| " + " | ".join(r) + " |")
    print()
    print("| synthesis | time | detail |")
    print("|---|---|---|")
    for r in syn:
        print("| " + " | ".join(r) + " |")
    batched = [float(r[1].split()[0].replace(",", "")) for r in rows[:4]]
    worst_syn = max(float(r[1].split()[0]) for r in syn)
    print()
    print(f"targets: batched >= 5,000 strides/s: {'met' if min(batched) >= 5000 else 'NOT met'} "
          f"(slowest {min(batched):,.0f}); synthesis <= 1 s: {'met' if worst_syn <= 1.0 else 'NOT met'} "
          f"(slowest {worst_syn:.3f} s)")


if __name__ == "__main__":
    main()
