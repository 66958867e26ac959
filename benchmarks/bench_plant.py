"""Plant speed: steps per second and real-time factor, ours (each backend and time-stepping scheme)
and MuJoCo's on the exported model, in one run.

Run: python benchmarks/bench_plant.py [--seconds 2] [--hop-seconds 2] [--repeat 3] [--batch-steps 200]

Standing case: the robot stands on flat ground under the standing controller at 1 kHz, with ideal
torque sources and with series-elastic actuators (the controller reads encoder angles from each
simulator's state, without noise).

* Ours: the minimal-coordinate plant with the compliant stick-slip ground, on each backend
  (``python``: the reference, ``Plant.step_python``; ``compiled``: the C++ core) and each scheme
  (``midpoint``: second order, the default; ``euler``: linearly implicit Euler, first order). The
  control period's substeps run in one ``plant.step_n`` call.
* MuJoCo, run the way its users run it: the MJCF export with the counterweight as a body
  (``to_mjcf(..., counterweight_body=True)``; no Python between steps), the control written into
  ``qfrc_applied`` once per 1 ms tick and ``mujoco.mj_step(m, d, nstep=n)`` for the tick's n steps,
  with its default Euler integrator and with ``implicitfast``.

Columns: "plant steps/s" times the stepping calls alone inside the standing closed loop (ours:
``step_n``; MuJoCo: ``mj_step(..., nstep=n)``, pure C stepping); "closed-loop RTF" the whole loop
with the controller (simulated over wall time); the ratios divide by MuJoCo Euler's at the same
actuators and dt.

Each case runs ``--repeat`` times (interleaved: ours and MuJoCo alternate) and the table shows the
best of them, the speed least disturbed by other work on the machine (its load average is printed).

Many steps per call (the second table, ``--batch-steps``, default 200): the same standing robot
with SEAs at dt = 0.5 ms, settled for 0.5 s under the standing controller, then stepped under its
last command held, ``--batch-steps`` steps per call (ours: ``plant.step_n``; MuJoCo:
``mj_step(m, d, nstep=...)``), each call from the settled state (restored outside the timing): the
plants' pure stepping speed, without the per-tick Python of the closed loop. Interleaved and best of
``--repeat`` as above.

Running case (the third table): the closed loop with ``RunningController(robot, mode="hop")`` on
the SEA plant (paper-300) from single-leg standing at dt = 0.5 ms, on both backends and with the
controller's tick in Python (its kernels compiled) and in the compiled core: the controller's share
of the tick and the loop's real-time factor.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from atrias_pin.control import RunningController, StandingController
from atrias_pin.interface import ACTUATORS, ENCODER_CHANNELS, Command, Measurement
from atrias_pin.model import load_robot, standing_configuration
from atrias_pin.model.robot import SEA_ACTUATORS
from atrias_pin.sim import Plant, compiled, load_actuator_params, load_sim_params, make_actuators

SCHEMES = ("midpoint", "euler")


def backends() -> tuple[str, ...]:
    return ("python", "compiled") if compiled.available() else ("python",)


def run_ours(robot, dt, seconds, mode="ideal", integrator="midpoint", backend="compiled"):
    """(plant steps per second, closed-loop real-time factor) on the standing case."""
    params = load_sim_params().with_step(dt=dt, integrator=integrator)
    plant = Plant(robot, params, actuators=make_actuators(robot, mode), backend=backend)
    st = plant.initial_state(standing_configuration(robot))
    ctrl = StandingController()
    ctrl.reset(Measurement(0.0, plant.encoders(st)))
    n = params.step.substeps
    plant_wall = 0.0
    t0 = time.perf_counter()
    for _ in range(int(round(seconds / 1e-3))):
        cmd = ctrl.step(Measurement(st.time, plant.encoders(st)))
        t1 = time.perf_counter()
        plant.step_n(st, cmd, n)
        plant_wall += time.perf_counter() - t1
    wall = time.perf_counter() - t0
    return st.time / dt / plant_wall, st.time / wall


def _mujoco_standing(robot, dt, mode, integrator):
    """MuJoCo's model of the standing case: (mujoco, model, data, encoder qpos addresses, actuated
    dofs, a reset StandingController, steps per 1 ms tick)."""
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
    return mujoco, m, d, qadr, act_dof, ctrl, n


def run_mujoco(robot, dt, seconds, mode="ideal", integrator="Euler"):
    """(steps per second of the ``mj_step(nstep=n)`` calls, closed-loop real-time factor) of
    MuJoCo on the standing case."""
    mujoco, m, d, qadr, act_dof, ctrl, n = _mujoco_standing(robot, dt, mode, integrator)
    step_wall = 0.0
    t0 = time.perf_counter()
    for _ in range(int(round(seconds / 1e-3))):
        cmd: Command = ctrl.step(Measurement(d.time, d.qpos[qadr].copy()))
        d.qfrc_applied[act_dof] = cmd.torques
        t1 = time.perf_counter()
        mujoco.mj_step(m, d, nstep=n)
        step_wall += time.perf_counter() - t1
    wall = time.perf_counter() - t0
    return d.time / dt / step_wall, d.time / wall


def _settled_ours(robot, dt, integrator, mode="sea", seconds=0.5):
    """(plant, state, command) after ``seconds`` of standing under the standing controller."""
    params = load_sim_params().with_step(dt=dt, integrator=integrator)
    plant = Plant(robot, params, actuators=make_actuators(robot, mode), backend="compiled")
    st = plant.initial_state(standing_configuration(robot))
    ctrl = StandingController()
    ctrl.reset(Measurement(0.0, plant.encoders(st)))
    cmd = None
    for _ in range(int(round(seconds / 1e-3))):
        cmd = ctrl.step(Measurement(st.time, plant.encoders(st)))
        plant.step_n(st, cmd, params.step.substeps)
    return plant, st, cmd


def run_ours_batch(robot, dt, seconds, steps, integrator="midpoint", mode="sea"):
    """Plant steps per second of ``plant.step_n(state, command, steps)`` calls from the settled
    standing state under its held command (``seconds`` simulated in all)."""
    plant, s0, cmd = _settled_ours(robot, dt, integrator, mode)
    calls = max(1, int(round(seconds / dt / steps)))
    wall = 0.0
    for _ in range(calls):
        st = s0.copy()
        t0 = time.perf_counter()
        plant.step_n(st, cmd, steps)
        wall += time.perf_counter() - t0
    return calls * steps / wall


def run_mujoco_batch(robot, dt, seconds, steps, integrator="Euler", mode="sea"):
    """The same for MuJoCo: ``mj_step(m, d, nstep=steps)`` calls from its settled standing state
    (``mj_copyData`` restores it, outside the timing)."""
    mujoco, m, d, qadr, act_dof, ctrl, n = _mujoco_standing(robot, dt, mode, integrator)
    for _ in range(500):
        cmd = ctrl.step(Measurement(d.time, d.qpos[qadr].copy()))
        d.qfrc_applied[act_dof] = cmd.torques
        mujoco.mj_step(m, d, nstep=n)
    settled = mujoco.MjData(m)
    mujoco.mj_copyData(settled, m, d)
    calls = max(1, int(round(seconds / dt / steps)))
    wall = 0.0
    for _ in range(calls):
        mujoco.mj_copyData(d, m, settled)
        t0 = time.perf_counter()
        mujoco.mj_step(m, d, nstep=steps)
        wall += time.perf_counter() - t0
    return calls * steps / wall


def _single_leg_start(robot):
    """Standing on the left leg under the COM (L = 0.9 m), the right leg retracted to 0.7 m (the
    hop's start in tests/test_control_running.py)."""
    return standing_configuration(robot, leg_length=0.9, swing_leg_length=0.7,
                                  leg_angles={"left": np.pi + 0.02, "right": np.pi})


def run_hop(robot, seconds, backend, dt=5e-4, compiled_tick=True):
    """(controller us per tick, plant steps/s, closed-loop RTF, fell, controller backend) of ``hop``
    on the SEA plant; ``compiled_tick`` False keeps the controller's tick in Python."""
    params = load_sim_params().with_step(dt=dt)
    plant = Plant(robot, params, actuators=make_actuators(robot, "sea", "paper-300"), backend=backend)
    st = plant.initial_state(_single_leg_start(robot))
    ctrl = RunningController(robot, mode="hop", actuators="sea", torque_limit=300.0,
                             compiled_tick=compiled_tick)
    ctrl.reset(Measurement(0.0, plant.encoders(st)))
    n = params.step.substeps
    ctrl_wall = plant_wall = 0.0
    ticks = 0
    fell = ""
    t0 = time.perf_counter()
    for ticks in range(1, int(round(seconds / 1e-3)) + 1):
        t1 = time.perf_counter()
        cmd = ctrl.step(Measurement(st.time, plant.encoders(st)))
        t2 = time.perf_counter()
        plant.step_n(st, cmd, n)
        plant_wall += time.perf_counter() - t2
        ctrl_wall += t2 - t1
        if abs(st.q[2]) > np.radians(60.0):
            fell = f"fell at {st.time:.2f} s"
            break
    wall = time.perf_counter() - t0
    return ctrl_wall / ticks * 1e6, st.time / dt / plant_wall, st.time / wall, fell, ctrl.backend


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per standing case")
    ap.add_argument("--hop-seconds", type=float, default=2.0, help="simulated seconds of hopping")
    ap.add_argument("--repeat", type=int, default=3, help="runs per case; the best is shown")
    ap.add_argument("--batch-steps", type=int, default=200,
                    help="steps per call of the many-steps table (0: no such table)")
    ap.add_argument("--batch-seconds", type=float, default=2.0,
                    help="simulated seconds per case of the many-steps table")
    args = ap.parse_args()
    robot = load_robot()
    print(f"load average before: {os.getloadavg()[0]:.2f}; backends: {', '.join(backends())}"
          + ("" if compiled.available() else f" (compiled: {compiled.unavailable_reason()})"))
    print(f"standing on flat ground, standing controller at 1 kHz, {args.seconds:g} s simulated per case")
    print("ideal: torque sources on the segments; sea: rotors + leaf springs (ours also motor electrics,")
    print("current limits and gearbox friction; MuJoCo: springs as fixed tendons, ideal rotor torque)")
    print(f"| actuators | dt (ms) | simulator | plant steps/s | closed-loop RTF | steps/s ratio | "
          f"RTF ratio |")
    print("|---|---|---|---|---|---|---|")
    for mode in ("ideal", "sea"):
        for dt in (5e-4, 1e-3):
            cases = {f"ours {b} {s}": (lambda b=b, s=s: run_ours(robot, dt, args.seconds, mode, s, b))
                     for b in backends() for s in SCHEMES}
            for integ in ("Euler", "implicitfast"):
                cases[f"MuJoCo {integ}"] = lambda integ=integ: run_mujoco(robot, dt, args.seconds,
                                                                          mode, integ)
            best = {name: (0.0, 0.0) for name in cases}
            for _ in range(max(1, args.repeat)):
                for name, case in cases.items():
                    try:
                        steps, rtf = case()
                    except Exception as exc:  # noqa: BLE001 - reported in the table
                        steps, rtf = float("nan"), float("nan")
                        print(f"{name} at dt = {dt}: {type(exc).__name__}: {exc}")
                    best[name] = (max(best[name][0], steps), max(best[name][1], rtf))
            rows = [(name, *value) for name, value in best.items()]
            ref_steps, ref_rtf = best["MuJoCo Euler"]
            for name, steps, rtf in rows:
                print(f"| {mode} | {dt * 1e3:.2f} | {name} | {steps:.0f} | {rtf:.2f} | "
                      f"{steps / ref_steps:.2f} | {rtf / ref_rtf:.2f} |")
    if args.batch_steps > 0 and compiled.available():
        k = args.batch_steps
        print()
        print(f"many steps per call: sea, dt = 0.50 ms, {k} steps per call from the settled standing "
              f"state under its held command, {args.batch_seconds:g} s simulated per case")
        print("| actuators | dt (ms) | simulator | steps per call | plant steps/s | steps/s ratio |")
        print("|---|---|---|---|---|---|")
        cases = {f"ours compiled {s}": (lambda s=s: run_ours_batch(robot, 5e-4, args.batch_seconds,
                                                                     k, s))
                 for s in SCHEMES}
        for integ in ("Euler", "implicitfast"):
            cases[f"MuJoCo {integ}"] = lambda integ=integ: run_mujoco_batch(
                robot, 5e-4, args.batch_seconds, k, integ)
        best = {name: 0.0 for name in cases}
        for _ in range(max(1, args.repeat)):
            for name, case in cases.items():
                best[name] = max(best[name], case())
        for name, steps in best.items():
            print(f"| sea | 0.50 | {name} | {k} | {steps:.0f} | {steps / best['MuJoCo Euler']:.2f} |")
    print()
    print(f"hop (RunningController(robot, mode='hop')) on the SEA plant (paper-300) from single-leg "
          f"standing, dt = 0.5 ms, {args.hop_seconds:g} s")
    print("(controller backend: compiled = the whole tick in the compiled core, kernels = the tick in")
    print("Python with its compiled kernels, python = all in Python)")
    print("| backend | controller backend | controller (us/tick) | plant steps/s | plant-only RTF | "
          "closed-loop RTF | |")
    print("|---|---|---|---|---|---|---|")
    for backend in backends():
        for tick in (False, True):
            runs = [run_hop(robot, args.hop_seconds, backend, compiled_tick=tick)
                    for _ in range(max(1, args.repeat))]
            us, steps, rtf = min(r[0] for r in runs), max(r[1] for r in runs), max(r[2] for r in runs)
            fell, cb = runs[0][3], runs[0][4]
            if not tick or cb == "compiled":
                print(f"| {backend} | {cb} | {us:.0f} | {steps:.0f} | {steps * 5e-4:.1f} | {rtf:.2f} | "
                      f"{fell} |")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
