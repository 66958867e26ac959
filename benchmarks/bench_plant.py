"""Plant speed: steps per second and real-time factor, ours (each time-stepping scheme) and MuJoCo's
on the exported model, in one run.

Run: python benchmarks/bench_plant.py [--seconds 2]

Every case simulates the robot standing on flat ground under the same standing controller at 1 kHz,
with ideal torque sources and with series-elastic actuators (the controller reads encoder angles from
each simulator's state, without noise).

* Ours: the minimal-coordinate plant with the compliant stick-slip ground, each scheme
  (``midpoint``: second order, the default; ``euler``: linearly implicit Euler, first order); the
  ``scheme cost`` column is the plant's time per step with the scheme over the euler scheme's, in
  this run.
* MuJoCo, run the way its users run it: the MJCF export with the counterweight as a body
  (``to_mjcf(..., counterweight_body=True)``; no Python between steps), the control written into
  ``qfrc_applied`` once per 1 ms tick and ``mujoco.mj_step(m, d, nstep=n)`` for the tick's n steps,
  with its default Euler integrator and with ``implicitfast``.

Columns: "plant steps/s" times the stepping alone (ours: the plant's steps inside the closed loop;
MuJoCo: the same nstep loop without the controller, pure C stepping); "closed-loop RTF" the whole
loop with the standing controller (simulated over wall time).

The RTF ratio compares our closed loop with MuJoCo's (Euler) closed loop at the same dt.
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

SCHEMES = ("midpoint", "euler")


def run_ours(robot, dt, seconds, mode="ideal", integrator="midpoint"):
    """(plant steps per second, closed-loop real-time factor)."""
    params = load_sim_params().with_step(dt=dt, integrator=integrator)
    plant = Plant(robot, params, actuators=make_actuators(robot, mode))
    st = plant.initial_state(standing_configuration(robot))
    ctrl = StandingController()
    ctrl.reset(Measurement(0.0, plant.encoders(st)))
    n = params.step.substeps
    plant_wall = 0.0
    t0 = time.perf_counter()
    for _ in range(int(round(seconds / 1e-3))):
        cmd = ctrl.step(Measurement(st.time, plant.encoders(st)))
        t1 = time.perf_counter()
        for _ in range(n):
            plant.step(st, cmd)
        plant_wall += time.perf_counter() - t1
    wall = time.perf_counter() - t0
    return st.time / dt / plant_wall, st.time / wall


def run_mujoco(robot, dt, seconds, mode="ideal", integrator="Euler", controller=True):
    """(steps per second, real-time factor) of MuJoCo stepping with ``nstep`` per 1 ms tick; with
    ``controller`` False the command is held at zero and only the stepping is timed."""
    import mujoco

    from atrias_pin.model import load_mujoco_model, mujoco_joint_map, set_mujoco_state

    springs = None
    if mode == "sea":
        p = load_actuator_params("paper", "paper-300")
        springs = {a: (p.sea.stiffness[a], p.sea.damping) for a in SEA_ACTUATORS}
    m, d = load_mujoco_model(robot, timestep=dt, contact=True, integrator=integrator,
                             sea_springs=springs, counterweight_body=True)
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
    ticks = int(round(seconds / 1e-3))
    t0 = time.perf_counter()
    if controller:
        for _ in range(ticks):
            cmd: Command = ctrl.step(Measurement(d.time, d.qpos[qadr].copy()))
            d.qfrc_applied[act_dof] = cmd.torques
            mujoco.mj_step(m, d, nstep=n)
    else:
        for _ in range(ticks):
            mujoco.mj_step(m, d, nstep=n)
    wall = time.perf_counter() - t0
    return d.time / dt / wall, d.time / wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per case")
    args = ap.parse_args()
    robot = load_robot()
    print(f"standing on flat ground, standing controller at 1 kHz, {args.seconds:g} s simulated per case")
    print("ideal: torque sources on the segments; sea: rotors + leaf springs (ours also motor electrics,")
    print("current limits and gearbox friction; MuJoCo: springs as fixed tendons, ideal rotor torque)")
    print(f"{'actuators':>9} | {'dt (ms)':>7} | {'simulator':>27} | {'plant steps/s':>13} | "
          f"{'closed-loop RTF':>15} | {'scheme cost':>11} | {'RTF ratio':>9}")
    for mode in ("ideal", "sea"):
        for dt in (5e-4, 1e-3):
            ours = {s: run_ours(robot, dt, args.seconds, mode, s) for s in SCHEMES}
            mj = {}
            for integ in ("Euler", "implicitfast"):
                try:
                    mj[integ] = (run_mujoco(robot, dt, args.seconds, mode, integ, controller=False)[0],
                                 run_mujoco(robot, dt, args.seconds, mode, integ)[1])
                except Exception as exc:  # noqa: BLE001 - reported in the table
                    mj[integ] = (float("nan"), float("nan"))
                    print(f"MuJoCo {integ} at dt = {dt}: {type(exc).__name__}: {exc}")
            ref_rtf = mj["Euler"][1]
            for s in SCHEMES:
                steps, rtf = ours[s]
                cost = ours["euler"][0] / steps
                print(f"{mode:>9} | {dt * 1e3:7.2f} | {'ours ' + s:>27} | {steps:13.0f} | {rtf:15.2f} | "
                      f"{cost:11.2f} | {rtf / ref_rtf:9.2f}")
            for integ, (steps, rtf) in mj.items():
                print(f"{mode:>9} | {dt * 1e3:7.2f} | {'MuJoCo ' + integ:>27} | "
                      f"{steps:13.0f} | {rtf:15.2f} | {'':>11} | {'':>9}")


if __name__ == "__main__":
    main()
