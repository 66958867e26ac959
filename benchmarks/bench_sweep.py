"""Benchmark of the sweep engine (atrias_pin.experiments): points per second with 1 and 2 workers
on the same sweep, on the process pool (the default) and on Dask's LocalCluster (scheduler="local"). Prints a table.

Each point is a standing run on flat ground with the default preset (SEA actuators, dt 0.5 ms),
written to its run directory (keep_runs). "wall" is the whole run_sweep call: cluster or pool
start-up (worker processes importing atrias_pin), the points, the records and results.parquet,
shutdown; "after the first" is the rate from the first finished point to the last (start-up left
out). The scaling columns divide by the 1-worker rate of the same backend.

    python benchmarks/bench_sweep.py [--points 8] [--duration 1.0] [--workers 1 2]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from datetime import datetime
from pathlib import Path

from atrias_pin.experiments import run_sweep, sweep_spec_from_dict


def bench(backend: str, workers: int, n_points: int, duration: float, root: Path) -> dict:
    spec = sweep_spec_from_dict({"base": {"terrain": "flat", "duration": duration},
                                 "grid": {"seed": list(range(n_points))}})
    # the process pool is the default; Dask's LocalCluster is scheduler="local"
    scheduler = "local" if backend == "dask" else None
    t0 = time.perf_counter()
    table = run_sweep(spec, root / f"{backend}-{workers}", workers=workers, scheduler=scheduler,
                      progress=False)
    wall = time.perf_counter() - t0
    assert (table["status"] == "completed").all() and len(table) == n_points
    # steady state: points finished after the first one, over the time since the first finished
    finished = sorted(datetime.fromisoformat(json.loads(p.read_text())["finished_utc"]).timestamp()
                      for p in (root / f"{backend}-{workers}" / "points").glob("*.json"))
    span = finished[-1] - finished[0]
    return {"backend": backend, "workers": workers, "wall": wall, "points_per_s": n_points / wall,
            "steady": (n_points - 1) / span if span > 0 else float("nan"),
            "point_wall": float(table["wall_time"].mean())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--points", type=int, default=8)
    ap.add_argument("--duration", type=float, default=1.0, help="simulated seconds per point")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--backends", nargs="+", default=["dask", "pool"], choices=["dask", "pool"])
    args = ap.parse_args()
    rows = []
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        for backend in args.backends:
            for w in args.workers:
                rows.append(bench(backend, w, args.points, args.duration, Path(tmp)))
    print(f"{args.points} points of {args.duration:g} s standing (flat, sea, dt 0.5 ms), keep_runs; "
          f"{os.cpu_count()} cores, 1-min load average {load_before:.2f} before, "
          f"{os.getloadavg()[0]:.2f} after\n")
    print("| backend | workers | wall (s) | points/s | scaling | points/s after the first | scaling "
          "| mean point wall (s) |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        base = next((b for b in rows if b["backend"] == r["backend"] and b["workers"] == 1), None)
        scale = f"{r['points_per_s'] / base['points_per_s']:.2f}" if base else "-"
        steady = f"{r['steady'] / base['steady']:.2f}" if base else "-"
        print(f"| {r['backend']} | {r['workers']} | {r['wall']:.2f} | {r['points_per_s']:.2f} | {scale} | "
              f"{r['steady']:.2f} | {steady} | {r['point_wall']:.2f} |")


if __name__ == "__main__":
    main()
