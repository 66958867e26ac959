"""Instructions the compiled core executes in the hop closed loop, counted by Valgrind's callgrind:
a figure of the code, not of the machine's load (wall-clock times on a shared 2-core VM move by 2x
from run to run; these counts repeat to 0.1 %).

Run: python benchmarks/bench_instructions.py [--seconds 1] [--python PYTHON] [--path CHECKOUT]

The loop is bench_plant.py's hop case (``run_hop``: ``RunningController(robot, mode="hop")`` on the
compiled SEA plant, paper-300, from single-leg standing, dt = 0.5 ms, the compiled tick), for
``--seconds`` simulated seconds. Collection is on only inside ``PlantCore::step_n`` (the plant's
steps) and ``RunningControllerCore::step`` (the controller's tick), so Python, the import and the
set-up are not counted. The table gives the inclusive count of each core function per control tick
(1 ms). ``--path`` and ``--python`` count another checkout (its ``benchmarks/bench_plant.py`` and
its built core, e.g. a worktree of an older commit with its extension beside its sources), for a
before / after in one run.

Needs ``valgrind`` (Debian: ``apt-get install valgrind``); about 2 minutes a simulated second.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

#: The core functions reported (substrings of callgrind's demangled names), in table order.
FUNCTIONS = (
    ("plant steps", "atrias_core::PlantCore::step_n("),
    ("  of which the contact solve", "atrias_core::PlantCore::solve_contacts("),
    ("controller tick", "atrias_core::RunningControllerCore::step("),
    ("  of which eq. (4)'s terms", "atrias_core::StanceCore::compute("),
    ("  of which the estimator", "atrias_core::StateEstimatorCore::update("),
)

_CHILD = """
import sys
sys.path.insert(0, {bench!r})
from bench_plant import run_hop
from atrias_pin.model import load_robot
run_hop(load_robot(), {seconds!r}, "compiled", compiled_tick=True)
"""


def count(python: str, checkout: Path, seconds: float) -> tuple[dict[str, int], dict[str, int]]:
    """(inclusive instructions, calls) per function of :data:`FUNCTIONS` over the run."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "callgrind.out"
        env = dict(os.environ)
        if checkout.resolve() != Path(__file__).resolve().parents[1]:
            env["PYTHONPATH"] = str(checkout)
        cmd = ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", "--collect-atstart=no",
               "--toggle-collect=atrias_core::PlantCore::step_n*",
               "--toggle-collect=atrias_core::RunningControllerCore::step*",
               python, "-c", _CHILD.format(bench=str(checkout / "benchmarks"), seconds=seconds)]
        run = subprocess.run(cmd, env=env, cwd=tmp, capture_output=True, text=True)
        if run.returncode != 0:
            raise SystemExit(f"bench_instructions: the counted run failed:\n{run.stderr[-2000:]}")
        text = subprocess.run(["callgrind_annotate", "--inclusive=yes", "--tree=caller", str(out)],
                              capture_output=True, text=True, check=True).stdout
    return parse(text)


def parse(text: str) -> tuple[dict[str, int], dict[str, int]]:
    """(inclusive instructions, calls) per function of :data:`FUNCTIONS` from the text of
    ``callgrind_annotate --inclusive=yes --tree=caller``."""
    totals, calls = {}, {}
    for label, name in FUNCTIONS:
        # the function's own line: "  N (p%)  *  file:function" in the caller tree
        m = re.search(r"^\s*([\d,]+) \([^)]*\)\s+\*\s+\S*?" + re.escape(name), text, re.MULTILINE)
        totals[label] = int(m.group(1).replace(",", "")) if m else 0
        # calls: the sum of "N (p%)  <  caller (Kx)" lines above it
        block = text[:m.start()].rsplit("\n\n", 1)[-1] if m else ""
        calls[label] = sum(int(k.replace(",", "")) for k in re.findall(r"\(([\d,]+)x\)", block))
    return totals, calls


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=1.0, help="simulated seconds of hopping")
    ap.add_argument("--python", default=sys.executable, help="the interpreter of the counted run")
    ap.add_argument("--path", type=Path, default=Path(__file__).resolve().parents[1],
                    help="the checkout whose benchmarks/bench_plant.py and core are counted")
    args = ap.parse_args()
    for tool in ("valgrind", "callgrind_annotate"):
        if shutil.which(tool) is None:
            raise SystemExit(f"bench_instructions: {tool} not found (Debian: apt-get install valgrind)")
    if not args.seconds > 0:
        raise SystemExit(f"bench_instructions: --seconds = {args.seconds}: must be > 0")
    totals, calls = count(args.python, args.path, args.seconds)
    ticks = int(round(args.seconds / 1e-3))
    print(f"hop closed loop, compiled plant and tick, dt 0.5 ms, {args.seconds:g} s ({ticks} ticks), "
          f"checkout {args.path}")
    print("| core function | instructions / tick | calls | instructions / call |")
    print("|---|---|---|---|")
    for label, _ in FUNCTIONS:
        n, c = totals[label], calls[label]
        per_call = f"{n / c:,.0f}" if c else "-"
        print(f"| {label} | {n / ticks:,.0f} | {c} | {per_call} |")
    both = totals["plant steps"] + totals["controller tick"]
    print(f"| plant + controller | {both / ticks:,.0f} | | |")


if __name__ == "__main__":
    main()
