"""Plant speed: steps per second and real-time factor, ours and MuJoCo's on the exported model.

Run: python benchmarks/bench_plant.py [--seconds 2]

Both simulate the robot standing on flat ground under the same standing controller at 1 kHz, with
ideal torque sources and with series-elastic actuators (the
controller reads encoder angles from each simulator's state, without noise). Ours: the minimal-
coordinate plant with the compliant stick-slip ground (linearly implicit Euler). MuJoCo: the MJCF
export (`atrias_pin.model.to_mjcf`, closures as connect equalities) with MuJoCo's own soft contact,
its default semi-implicit Euler integrator. Printed as one table; the ratio column is our real-time
factor over MuJoCo's at the same dt.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from atrias_pin.control import StandingController
from atrias_pin.interface import ACTUATORS, ENCODER_CHANNELS, Command, Measurement
from atrias_pin.model import load_robot, standing_configuration
from atrias_pin.model.robot import SEA_ACTUATORS
from atrias_pin.sim import Plant, load_actuator_params, load_sim_params, make_actuators


def run_ours(robot, dt, seconds, mode="ideal"):
    params = load_sim_params().with_step(dt=dt)
    plant = Plant(robot, params, actuators=make_actuators(robot, mode))
    st = plant.initial_state(standing_configuration(robot))
    ctrl = StandingController()
    ctrl.reset(Measurement(0.0, plant.encoders(st)))
    n = params.step.substeps
    t0 = time.perf_counter()
    for _ in range(int(round(seconds / 1e-3))):
        cmd = ctrl.step(Measurement(st.time, plant.encoders(st)))
        for _ in range(n):
            plant.step(st, cmd)
    wall = time.perf_counter() - t0
    return st.time / dt / wall, st.time / wall


def run_mujoco(robot, dt, seconds, mode="ideal"):
    import mujoco

    from atrias_pin.model import apply_counterweight, load_mujoco_model, mujoco_joint_map, set_mujoco_state

    springs = None
    if mode == "sea":
        p = load_actuator_params("paper", "paper-300")
        springs = {a: (p.sea.stiffness[a], p.sea.damping) for a in SEA_ACTUATORS}
    m, d = load_mujoco_model(robot, timestep=dt, contact=True, integrator="Euler", sea_springs=springs)
    jmap = mujoco_joint_map(robot, m)
    set_mujoco_state(robot, m, d, standing_configuration(robot))
    qadr = np.array([jmap[c][0] for c in ENCODER_CHANNELS])
    act_dof = []
    for a in ACTUATORS:
        side, part = a.split("_")
        # sea: the command drives the rotor joint (an ideal motor torque; no electrics in MuJoCo)
        joint = f"{side}_hip_abduction" if part == "abduction" else \
            f"{side}_{'motor' if mode == 'sea' else 'thigh'}_{part}"
        act_dof.append(jmap[joint][1])
    act_dof = np.array(act_dof)
    ctrl = StandingController()
    ctrl.reset(Measurement(0.0, d.qpos[qadr].copy()))
    n = int(round(1e-3 / dt))
    t0 = time.perf_counter()
    for _ in range(int(round(seconds / 1e-3))):
        cmd: Command = ctrl.step(Measurement(d.time, d.qpos[qadr].copy()))
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[act_dof] = cmd.torques
        for _ in range(n):
            apply_counterweight(m, d, robot)
            mujoco.mj_step(m, d)
    wall = time.perf_counter() - t0
    return d.time / dt / wall, d.time / wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per case")
    args = ap.parse_args()
    robot = load_robot()
    rows = []
    for mode in ("ideal", "sea"):
        for dt in (5e-4, 1e-3):
            ours = run_ours(robot, dt, args.seconds, mode)
            try:
                mj = run_mujoco(robot, dt, args.seconds, mode)
            except Exception as exc:  # noqa: BLE001 - reported in the table
                mj = (float("nan"), float("nan"))
                print(f"MuJoCo at dt = {dt}: {type(exc).__name__}: {exc}")
            rows.append((mode, dt, *ours, *mj))
    print(f"standing on flat ground, standing controller at 1 kHz, {args.seconds:g} s simulated per case")
    print("ideal: torque sources on the segments; sea: rotors + leaf springs (ours also motor electrics,")
    print("current limits and gearbox friction; MuJoCo: springs as fixed tendons, ideal rotor torque)")
    print(f"{'actuators':>9} | {'dt (ms)':>7} | {'ours steps/s':>12} | {'ours RTF':>8} | "
          f"{'MuJoCo steps/s':>14} | {'MuJoCo RTF':>10} | {'RTF ratio':>9}")
    for mode, dt, s1, r1, s2, r2 in rows:
        print(f"{mode:>9} | {dt * 1e3:7.2f} | {s1:12.0f} | {r1:8.2f} | {s2:14.0f} | {r2:10.2f} | "
              f"{r1 / r2:9.2f}")


if __name__ == "__main__":
    main()
