"""Accuracy versus step, in one table: our plant (each time-stepping scheme) and MuJoCo (Euler,
implicitfast, RK4) on the exported model, each against its own tiny-step reference.

Run: python benchmarks/bench_accuracy.py [--quick]

Three cases, each at dt = 1, 0.5, 0.25, 0.125 ms:

* ``ringing``: the leaf springs ringing with zero gravity, spring damping b = 0, no gearbox friction,
  zero command (our SEA plant; MuJoCo with the springs as undamped fixed tendons): the energy error
  is |E(0.3 s) - E(0)| / E(0); an undamped spring should keep its energy.
* ``swing``: a passive swing with gravity (no contact, hard stops away), 1 s: energy error
  max |E - E0| / |E0|, and trajectory error max |q(1 s) - q_ref(1 s)| (rad) against the same
  simulator at 1/32 ms.
* ``drop``: a 5 cm drop and 1 s of standing under the standing controller at 1 kHz (no sensor noise):
  trajectory error max |COM height - reference| (mm) over the run, reference the same simulator at
  1/32 ms (contact models differ between the two simulators: ours is the compliant Geyer-lab
  ground, MuJoCo's its soft constraint).

``--long-swing``: instead, the swing above run for 10 s on our midpoint scheme at each dt (it
tumbles: joints at 70-85 rad/s, kinetic energy above 1000 J): the energy drift (least-squares slope,
relative, per second) and the largest deviation, sampled every 5 ms.

Cost per step (us): wall time of the stepping over the steps taken (ours: Python; MuJoCo: its C
step called from the same Python loop, `mj_step(m, d, nstep=n)` per 1 ms tick, the counterweight
as a body).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import mujoco
import numpy as np

from atrias_pin.control import StandingController
from atrias_pin.interface import ACTUATORS, ENCODER_CHANNELS, Command, Measurement
from atrias_pin.model import (com_state, full_configuration, leg_configuration, load_mujoco_model,
                              load_robot, mujoco_joint_map, pinocchio_state, set_mujoco_state,
                              standing_configuration)
from atrias_pin.model.robot import SEA_ACTUATORS
from atrias_pin.sim import FlatTerrain, Plant, SeaActuators, load_actuator_params, load_sim_params

SCHEMES = ("midpoint", "euler")
MJ_INTEGRATORS = ("Euler", "implicitfast", "RK4")


def _quiet(dt, integrator):
    p = load_sim_params()
    p = dataclasses.replace(p, sensors=dataclasses.replace(p.sensors, noise_std=0.0))
    return p.with_step(dt=dt, integrator=integrator)


def _swing_start(robot):
    c = {"boom_roll": 0.6, "torso_pitch": 0.1}
    c.update(leg_configuration(robot, "left", 0.75, np.pi - 0.3, 0.05))
    c.update(leg_configuration(robot, "right", 0.8, np.pi + 0.25, 0.03))
    return full_configuration(robot, c)


def _ring_start(robot):
    c = {"boom_roll": 0.3}
    for side, angle in (("left", np.pi - 0.2), ("right", np.pi + 0.2)):
        c.update(leg_configuration(robot, side, 0.8, angle))
    c["left_motor_front"] += 0.05
    c["right_motor_back"] -= 0.04
    return full_configuration(robot, c)


def _weightless():
    r = load_robot()
    r.model.gravity.linear[:] = 0.0
    r.counterweight_mass = 0.0
    return r


# ------------------------------------------------------------------------------------------ ours
def ours_ring(robot, dt, scheme, seconds=0.3):
    acts = load_actuator_params().with_(
        sea={"damping": 0.0}, friction={"breakaway_torque": 0.0, "coulomb_torque": 0.0, "viscous": 0.0})
    plant = Plant(robot, _quiet(dt, scheme), FlatTerrain(-10.0), SeaActuators(robot, acts))
    st = plant.initial_state(_ring_start(robot))
    e0 = plant.energy(st)
    n = int(round(seconds / dt))
    t0 = time.perf_counter()
    for _ in range(n):
        plant.step(st, Command())
    cost = (time.perf_counter() - t0) / n
    return abs(plant.energy(st) - e0) / e0, None, cost


def ours_swing(robot, dt, scheme, seconds=1.0):
    plant = Plant(robot, _quiet(dt, scheme), FlatTerrain(-10.0))
    plant.stop_rows = np.zeros((0, plant.n))
    plant.stop_lower = plant.stop_upper = np.zeros(0)
    st = plant.initial_state(_swing_start(robot))
    e0 = plant.energy(st)
    worst = 0.0
    n = int(round(seconds / dt))
    wall = 0.0
    for _ in range(n):
        t0 = time.perf_counter()
        plant.step(st, Command())
        wall += time.perf_counter() - t0
        worst = max(worst, abs(plant.energy(st) - e0))
    return worst / abs(e0), st.q.copy(), wall / n


def ours_drop(robot, dt, scheme, seconds=1.0):
    plant = Plant(robot, _quiet(dt, scheme))
    st = plant.initial_state(standing_configuration(robot, ground_height=0.05))
    ctrl = StandingController()
    ctrl.reset(Measurement(0.0, plant.encoders(st)))
    n = int(round(1e-3 / dt))
    z, wall = [], 0.0
    for _ in range(int(round(seconds * 1000))):
        cmd = ctrl.step(Measurement(st.time, plant.encoders(st)))
        t0 = time.perf_counter()
        for _ in range(n):
            plant.step(st, cmd)
        wall += time.perf_counter() - t0
        q, _ = plant.full(st)
        z.append(com_state(robot, q).z)
    return None, np.array(z), wall / (n * seconds * 1000)


# ------------------------------------------------------------------------------------------ MuJoCo
def _mj(robot, dt, integrator, **kw):
    m, d = load_mujoco_model(robot, timestep=dt, integrator=integrator, counterweight_body=True, **kw)
    return m, d, mujoco_joint_map(robot, m)


def _mj_energy(m, d):
    mujoco.mj_energyPos(m, d)
    mujoco.mj_energyVel(m, d)
    return float(d.energy[0] + d.energy[1])


def mj_ring(robot, dt, integrator, seconds=0.3):
    p = load_actuator_params()
    springs = {a: (p.sea.stiffness[a], 0.0) for a in SEA_ACTUATORS}
    m, d, jm = _mj(robot, dt, integrator, contact=False, sea_springs=springs)
    m.opt.gravity[:] = 0.0
    m.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    set_mujoco_state(robot, m, d, _ring_start(robot))
    mujoco.mj_forward(m, d)
    e0 = _mj_energy(m, d)
    n = int(round(seconds / dt))
    t0 = time.perf_counter()
    mujoco.mj_step(m, d, nstep=n)
    cost = (time.perf_counter() - t0) / n
    mujoco.mj_forward(m, d)
    return abs(_mj_energy(m, d) - e0) / e0, None, cost


def mj_swing(robot, dt, integrator, seconds=1.0):
    m, d, jm = _mj(robot, dt, integrator, contact=False, joint_limits=False)
    m.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    set_mujoco_state(robot, m, d, _swing_start(robot))
    mujoco.mj_forward(m, d)
    e0 = _mj_energy(m, d)
    worst, wall = 0.0, 0.0
    n = int(round(seconds / dt))
    per = max(1, int(round(1e-3 / dt)))
    for _ in range(n // per):
        t0 = time.perf_counter()
        mujoco.mj_step(m, d, nstep=per)
        wall += time.perf_counter() - t0
        worst = max(worst, abs(_mj_energy(m, d) - e0))
    q, _ = pinocchio_state(robot, m, d)
    from atrias_pin.model import independent_coordinates

    return worst / abs(e0), independent_coordinates(robot, q), wall / n


def mj_drop(robot, dt, integrator, seconds=1.0):
    m, d, jm = _mj(robot, dt, integrator, contact=True)
    set_mujoco_state(robot, m, d, standing_configuration(robot, ground_height=0.05))
    qadr = np.array([jm[c][0] for c in ENCODER_CHANNELS])
    dof = np.array([jm[f"{a.split('_')[0]}_hip_abduction" if a.endswith("abduction")
                       else f"{a.split('_')[0]}_thigh_{a.split('_')[1]}"][1] for a in ACTUATORS])
    ctrl = StandingController()
    ctrl.reset(Measurement(0.0, d.qpos[qadr].copy()))
    n = int(round(1e-3 / dt))
    z, wall = [], 0.0
    for _ in range(int(round(seconds * 1000))):
        cmd = ctrl.step(Measurement(d.time, d.qpos[qadr].copy()))
        d.qfrc_applied[dof] = cmd.torques
        t0 = time.perf_counter()
        mujoco.mj_step(m, d, nstep=n)
        wall += time.perf_counter() - t0
        q, _ = pinocchio_state(robot, m, d)
        z.append(com_state(robot, q).z)
    return None, np.array(z), wall / (n * seconds * 1000)


def long_swing(robot, seconds=10.0) -> None:
    """The swing start run for ``seconds`` on our midpoint scheme: drift and deviation per dt."""
    print(f"swing start, {seconds:g} s, ours midpoint (energy sampled every 5 ms)")
    print("| dt (ms) | drift (1/s) | max deviation | max joint speed (rad/s) | E0 (J) |")
    print("|---|---|---|---|---|")
    for dt in (1e-3, 5e-4, 2.5e-4, 1.25e-4):
        plant = Plant(robot, _quiet(dt, "midpoint"), FlatTerrain(-10.0))
        plant.stop_rows = np.zeros((0, plant.n))
        plant.stop_lower = plant.stop_upper = np.zeros(0)
        st = plant.initial_state(_swing_start(robot))
        e0 = plant.energy(st)
        every = int(round(5e-3 / dt))
        t, e, speed = [], [], 0.0
        for _ in range(int(round(seconds / dt / every))):
            plant.step_n(st, Command(), every)
            t.append(st.time)
            e.append(plant.energy(st))
            speed = max(speed, float(np.abs(st.v).max()))
        e = np.array(e) - e0
        drift = np.polyfit(np.array(t), e, 1)[0] / abs(e0)
        print(f"| {dt * 1e3:.3f} | {drift:.2e} | {np.abs(e).max() / abs(e0):.2e} | {speed:.0f} | "
              f"{e0:.1f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="dt 1 and 0.5 ms only, references at 1/8 ms")
    ap.add_argument("--long-swing", action="store_true", help="the 10 s swing's energy drift only")
    args = ap.parse_args()
    if args.long_swing:
        long_swing(load_robot())
        return
    robot, weightless = load_robot(), _weightless()
    dts = (1e-3, 5e-4) if args.quick else (1e-3, 5e-4, 2.5e-4, 1.25e-4)
    ref_dt = 1e-3 / (8 if args.quick else 32)
    sims = [(f"ours {s}", s, ours_ring, ours_swing, ours_drop) for s in SCHEMES] + \
           [(f"MuJoCo {i}", i, mj_ring, mj_swing, mj_drop) for i in MJ_INTEGRATORS]
    print("energy errors are relative; trajectory errors against the same simulator at "
          f"{ref_dt * 1e3:g} ms; cost per plant step in us")
    print(f"{'simulator':>20} | {'dt (ms)':>7} | {'ringing dE/E':>12} | {'swing dE/E':>10} | "
          f"{'swing q err (rad)':>17} | {'drop z err (mm)':>15} | {'cost (us)':>9}")
    for name, key, ring, swing, drop in sims:
        _, q_ref, _ = swing(robot, ref_dt, key)
        _, z_ref, _ = drop(robot, ref_dt, key)
        for dt in dts:
            ring_err, _, c1 = ring(weightless, dt, key)
            swing_err, q, c2 = swing(robot, dt, key)
            _, z, c3 = drop(robot, dt, key)
            q_err = float(np.max(np.abs(q - q_ref)))
            z_err = float(np.max(np.abs(z - z_ref))) if np.all(np.isfinite(z)) else float("inf")
            cost = 1e6 * float(np.mean([c1, c2, c3]))
            print(f"{name:>20} | {dt * 1e3:7.3f} | {ring_err:12.2e} | {swing_err:10.2e} | "
                  f"{q_err:17.2e} | {z_err * 1e3:15.4f} | {cost:9.1f}")


if __name__ == "__main__":
    main()
