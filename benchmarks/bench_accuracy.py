"""Accuracy versus step: our plant and MuJoCo, each against its own tiny-step reference.

Run: python benchmarks/bench_accuracy.py

Scenario: a 5 cm drop onto flat ground and 1 s of standing under the standing controller at 1 kHz
(no sensor noise). Error = max |COM height - reference| over the run, the reference being the same
simulator at dt = 1/16 ms. Then the speed comparison the simulator issue asks for: our real-time
factor at our stable dt against MuJoCo's at the largest dt that reaches the same accuracy.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np

from atrias_pin.control import StandingController
from atrias_pin.interface import ACTUATORS, ENCODER_CHANNELS, Measurement
from atrias_pin.model import (apply_counterweight, com_state, load_mujoco_model, load_robot,
                              mujoco_joint_map, pinocchio_state, set_mujoco_state,
                              standing_configuration)
from atrias_pin.sim import Plant, load_sim_params

SECONDS = 1.0


def ours(robot, q0, dt):
    plant = Plant(robot, load_sim_params().with_step(dt=dt))
    st = plant.initial_state(q0)
    ctrl = StandingController()
    ctrl.reset(Measurement(0.0, plant.encoders(st)))
    n = int(round(1e-3 / dt))
    z = []
    wall = 0.0
    for _ in range(int(SECONDS * 1000)):
        t0 = time.perf_counter()
        cmd = ctrl.step(Measurement(st.time, plant.encoders(st)))
        for _ in range(n):
            plant.step(st, cmd)
        wall += time.perf_counter() - t0
        q, _ = plant.full(st)
        z.append(com_state(robot, q).z)
    return np.array(z), SECONDS / wall


def mj(robot, q0, dt):
    m, d = load_mujoco_model(robot, timestep=dt, contact=True, integrator="implicitfast")
    jm = mujoco_joint_map(robot, m)
    set_mujoco_state(robot, m, d, q0)
    qadr = np.array([jm[c][0] for c in ENCODER_CHANNELS])
    dof = np.array([jm[f"{a.split('_')[0]}_hip_abduction" if a.endswith("abduction")
                       else f"{a.split('_')[0]}_thigh_{a.split('_')[1]}"][1] for a in ACTUATORS])
    ctrl = StandingController()
    ctrl.reset(Measurement(0.0, d.qpos[qadr].copy()))
    n = int(round(1e-3 / dt))
    z = []
    wall = 0.0
    for _ in range(int(SECONDS * 1000)):
        t0 = time.perf_counter()
        cmd = ctrl.step(Measurement(d.time, d.qpos[qadr].copy()))
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[dof] = cmd.torques
        for _ in range(n):
            apply_counterweight(m, d, robot)
            mujoco.mj_step(m, d)
        wall += time.perf_counter() - t0
        q, _ = pinocchio_state(robot, m, d)
        z.append(com_state(robot, q).z)
    return np.array(z), SECONDS / wall


def main() -> None:
    robot = load_robot()
    q0 = standing_configuration(robot, ground_height=0.05)
    dts = (1e-3, 5e-4, 2.5e-4, 1.25e-4)
    results = {}
    for name, fn in (("ours", ours), ("MuJoCo", mj)):
        ref, _ = fn(robot, q0, 1e-3 / 16)
        for dt in dts:
            z, rtf = fn(robot, q0, dt)
            err = float(np.max(np.abs(z - ref))) if np.all(np.isfinite(z)) else float("inf")
            results[name, dt] = (err, rtf)
    print("5 cm drop + 1 s standing, standing controller at 1 kHz; error = max |COM z - own reference|")
    print(f"{'simulator':>9} | {'dt (ms)':>7} | {'max error (mm)':>14} | {'RTF':>6}")
    for (name, dt), (err, rtf) in results.items():
        print(f"{name:>9} | {dt * 1e3:7.3f} | {err * 1e3:14.4f} | {rtf:6.2f}")
    for our_dt in (1e-3, 5e-4):
        e_ours, r_ours = results["ours", our_dt]
        ok = [dt for dt in dts if results["MuJoCo", dt][0] <= e_ours]
        if ok:
            dt_mj = max(ok)
            r_mj = results["MuJoCo", dt_mj][1]
            print(f"ours at {our_dt * 1e3:g} ms: error {e_ours * 1e3:.4f} mm, RTF {r_ours:.2f}; MuJoCo needs "
                  f"dt = {dt_mj * 1e3:g} ms for that accuracy (error {results['MuJoCo', dt_mj][0] * 1e3:.4f} mm), "
                  f"RTF {r_mj:.2f}; ratio {r_ours / r_mj:.2f}")
        else:
            print(f"ours at {our_dt * 1e3:g} ms: error {e_ours * 1e3:.4f} mm; MuJoCo reaches it at none of "
                  f"{[d * 1e3 for d in dts]} ms")


if __name__ == "__main__":
    main()
