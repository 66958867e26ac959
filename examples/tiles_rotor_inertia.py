"""The SEA robot on the +-4 % tiles with its sagittal rotors made lighter: the diagnosis of
docs/control.md ("What the SEA robot's tile runs do"). A diagnosis, not a model option: the robot's
rotors are 1.5e-3 kg m^2 (3.75 kg m^2 reflected, SIM-2015 and the paper).

Run:  python examples/tiles_rotor_inertia.py [--scales 1 0.5 0.25] [--seeds 16] [--workers 2]
                                              [--amplitude 0.04] [--torque-limit paper-300]
                                              [--controller-unaware]

For each scale s it writes a copy of the shipped ``paper`` preset with ``sagittal_rotor_inertia``
times s and (unless ``--controller-unaware``) the controller's ``control.sea.motor_inertia`` and
``control.swing.reflected_inertia`` times s, runs the running controller from the flying start on
random tiles for every seed (the same tiles and noise per seed for every scale) and prints a
markdown table of the runs that complete. 16 seeds x 3 scales x 30 s take about 3 minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import re
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import atrias_pin

PRESET = Path(atrias_pin.__file__).parent / "presets" / "paper.toml"
#: (TOML table, key) of the values scaled: the plant's rotor, the controller's two copies of it
SCALED = (("robot.transmission", "sagittal_rotor_inertia"), ("control.sea", "motor_inertia"),
          ("control.swing", "reflected_inertia"))


def scaled_preset(text: str, scale: float, controller_aware: bool = True) -> str:
    """The preset's TOML ``text`` with the rotor inertia (and the controller's copies) times ``scale``."""
    out, table, done = [], None, set()
    for line in text.splitlines(keepends=True):
        head = re.match(r"\s*\[([^\]]+)\]", line)
        if head:
            table = head.group(1).strip()
        for tab, key in SCALED:
            if not controller_aware and tab.startswith("control."):
                continue
            m = re.match(rf"(\s*{key}\s*=\s*)([0-9.eE+-]+)(.*)", line, re.S)
            if table == tab and m:
                line = f"{m.group(1)}{float(m.group(2)) * scale!r}{m.group(3)}"
                done.add((tab, key))
        out.append(line)
    wanted = {sk for sk in SCALED if controller_aware or not sk[0].startswith("control.")}
    if done != wanted:
        raise ValueError(f"preset {PRESET}: did not find {sorted(wanted - done)}")
    return "".join(out)


def run_one(preset: str, seed: int, amplitude: float, duration: float, torque_limit: str) -> tuple:
    from atrias_pin.control import RunningController, load_control_params
    from atrias_pin.model import load_robot, running_start
    from atrias_pin.sim import make_actuators, simulate
    from atrias_pin.sim.params import load_sim_params
    from atrias_pin.sim.terrain import PAPER_REST_LENGTH, random_tiles
    from atrias_pin.resolve import actuator_torque_limit

    robot = load_robot(preset)
    actuators = make_actuators(robot, "sea", torque_limit)
    limit = actuator_torque_limit(actuators)
    terrain = random_tiles(robot.travel_radius, PAPER_REST_LENGTH, amplitude=amplitude, seed=seed)
    start = running_start(robot)
    ctrl = RunningController(robot, load_control_params(preset, torque_limit=limit), mode="run",
                             actuators="sea", torque_limit=limit, start="running")
    r = simulate(robot, ctrl, terrain, duration=duration, seed=seed, params=load_sim_params(preset),
                 actuators=actuators, initial_configuration=start.q,
                 initial_velocity=start.v)
    return r.status, r.sim_time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scales", type=float, nargs="+", default=[1.0, 0.5, 0.25])
    ap.add_argument("--seeds", type=int, default=16)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--amplitude", type=float, default=0.04)
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--torque-limit", default="paper-300")
    ap.add_argument("--controller-unaware", action="store_true",
                    help="scale the plant's rotors only (the controller keeps 3.75 kg m^2)")
    args = ap.parse_args()
    text = PRESET.read_text()
    t0 = time.perf_counter()
    rows = []
    with tempfile.TemporaryDirectory() as tmp, ProcessPoolExecutor(args.workers) as pool:
        for scale in args.scales:
            path = Path(tmp) / f"rotor_{scale:g}.toml"
            path.write_text(scaled_preset(text, scale, not args.controller_unaware))
            jobs = [pool.submit(run_one, str(path), s, args.amplitude, args.duration, args.torque_limit)
                    for s in range(args.seeds)]
            res = [j.result() for j in jobs]
            falls = sorted(round(t, 1) for st, t in res if st != "completed")
            rows.append((scale, 3.75 * scale, sum(st == "completed" for st, _ in res), falls))
    print(f"tiles +-{100 * args.amplitude:g} % of l0, SEA {args.torque_limit}, {args.duration:g} s, seeds "
          f"0-{args.seeds - 1}, controller {'unaware' if args.controller_unaware else 'told'} "
          f"({time.perf_counter() - t0:.0f} s)")
    print("| rotor inertia scale | reflected (kg m^2) | runs completed | falls (s) |")
    print("|---|---|---|---|")
    for scale, refl, done, falls in rows:
        print(f"| {scale:g} | {refl:.3g} | {done} of {args.seeds} | {', '.join(map(str, falls)) or '-'} |")


if __name__ == "__main__":
    main()
