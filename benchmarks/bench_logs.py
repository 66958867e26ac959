"""Benchmark of the run directory writer and reader (atrias_pin.logs).

Appends N rows of ~80 float columns (+ 2 contact string columns) through
``RunWriter.append`` (one dict per tick, as a simulator loop does) and through
``RunWriter.append_many`` (column blocks), then reads the run back. Prints a table.

    /work/venv/bin/python benchmarks/bench_logs.py [--rows 100000] [--floats 80]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from atrias_pin.logs import RunWriter, read_run


def make_columns(n_floats: int) -> list[str]:
    names = ["time", "com_x", "com_z", "com_vx", "com_vz", "torso_pitch"]
    i = 0
    while len(names) < n_floats:
        names.append(f"q.joint_{i}" if i % 3 == 0 else f"v.joint_{i}" if i % 3 == 1 else f"ctrl.signal_{i}")
        i += 1
    return names


def bench(mode: str, rows: int, n_floats: int, compression: str, root: Path) -> dict:
    names = make_columns(n_floats)
    rng = np.random.default_rng(0)
    t = np.arange(rows) * 5e-4  # 2 kHz
    # Smooth signals with a little noise, like simulated joint angles and velocities.
    freq = 0.5 + 3.0 * rng.random(len(names))
    data = np.sin(2 * np.pi * freq * t[:, None] + np.arange(len(names))) \
        + 1e-4 * rng.standard_normal((rows, len(names)))
    data[:, 0] = t
    contact = np.where(np.sin(2 * np.pi * 1.5 * t) > 0, "stick", "none")
    run_dir = root / f"{mode}-{compression}"
    if mode == "append":
        # Build the per-tick dicts outside the timed region: a simulator has them anyway.
        ticks = []
        for i in range(rows):
            row = dict(zip(names, data[i].tolist()))
            row["contact.left"] = str(contact[i])
            row["contact.right"] = "none"
            ticks.append(row)
    start = time.perf_counter()
    writer = RunWriter(run_dir, metadata={"benchmark": mode}, compression=compression)
    t_open = time.perf_counter()
    if mode == "append":
        for row in ticks:
            writer.append(row)
    else:
        block = 2000
        for lo in range(0, rows, block):
            columns = {name: data[lo:lo + block, j] for j, name in enumerate(names)}
            columns["contact.left"] = contact[lo:lo + block]
            columns["contact.right"] = np.full(min(block, rows - lo), "none")
            writer.append_many(columns)
    t_append = time.perf_counter()
    writer.close()
    t_close = time.perf_counter()
    read_start = time.perf_counter()
    log = read_run(run_dir).log
    t_read = time.perf_counter() - read_start
    plain_start = time.perf_counter()
    pd.read_parquet(run_dir / "log.parquet")
    t_plain = time.perf_counter() - plain_start
    assert len(log) == rows and log.shape[1] == len(names) + 2
    size = (run_dir / "log.parquet").stat().st_size
    return {
        "mode": mode, "compression": compression, "rows": rows, "columns": len(names) + 2,
        "open_s": t_open - start, "append_s": t_append - t_open,
        "rows_per_s": rows / (t_append - t_open), "close_s": t_close - t_append,
        "file_MB": size / 1e6, "read_run_s": t_read, "pd.read_parquet_s": t_plain,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=100_000)
    parser.add_argument("--floats", type=int, default=80)
    parser.add_argument("--compression", nargs="+", default=["zstd", "snappy"])
    args = parser.parse_args()
    root = Path(tempfile.mkdtemp(prefix="bench_logs_"))
    try:
        results = [bench(mode, args.rows, args.floats, codec, root)
                   for codec in args.compression for mode in ("append", "append_many")]
    finally:
        shutil.rmtree(root, ignore_errors=True)
    table = pd.DataFrame(results)
    with pd.option_context("display.width", 200, "display.float_format", "{:.3g}".format):
        print(table.to_string(index=False))
    print(f"\nraw float64 data: {args.rows * args.floats * 8 / 1e6:.1f} MB")


if __name__ == "__main__":
    main()
