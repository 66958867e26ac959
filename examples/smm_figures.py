"""Figures and tables of docs/smm.md: the paper's swing-leg policy against synthesized deadbeat policies.

Run:  python examples/smm_figures.py [--out docs/figures] [--update-docs docs/smm.md] [--quick]

Writes docs/figures/smm_policies.png, smm_next_apex.png, smm_return_map.png, smm_stride.png, prints the
numbers quoted in docs/smm.md and the table of tolerated ground changes (markdown).  With
``--update-docs`` the blocks between ``<!-- smm_figures:NAME -->`` and ``<!-- /smm_figures:NAME -->`` in
that file are replaced by the freshly computed ones.  ``--quick`` uses fewer strides (for a smoke run).
Takes about 3-5 minutes on 2 cores (the terrain bisections dominate).
"""

from __future__ import annotations

import argparse
import math
import re
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from atrias_pin.smm import (  # noqa: E402
    PAPER_PARAMS,
    PAPER_POLICY,
    ConstantAnglePolicy,
    apex_deadbeat_policy,
    apex_error_over_ground,
    deadbeat_policy,
    return_map,
    stride,
    tolerated_amplitude,
    tolerated_step,
)

P = PAPER_PARAMS
Y0, V0 = 1.057112, 1.5
E_SYS = P.apex_energy(Y0, V0)
L0 = P.rest_length
REFS = ("conserved", "ground")
GROUND_RANGE = (-0.8, 0.06)  # m; 87 nodes, 1 cm apart


def build_policies():
    fp = stride(P, Y0, V0, 0.0, PAPER_POLICY)
    return {
        "paper polynomial": PAPER_POLICY,
        "apex-deadbeat (synth.)": apex_deadbeat_policy(P, Y0, V0, (0.95, 1.2)),
        "ground-deadbeat, conserved (synth.)": deadbeat_policy(P, Y0, V0, GROUND_RANGE, "conserved", n_ground=87),
        "ground-deadbeat, ground (synth.)": deadbeat_policy(P, Y0, V0, GROUND_RANGE, "ground", n_ground=87),
        f"fixed angle {math.degrees(fp.touchdown_angle):.2f} deg": ConstantAnglePolicy(fp.touchdown_angle),
    }


STYLE = {
    "paper polynomial": dict(color="k", lw=2.2),
    "apex-deadbeat (synth.)": dict(color="tab:orange", lw=1.6, ls="--"),
    "ground-deadbeat, conserved (synth.)": dict(color="tab:blue", lw=1.6),
    "ground-deadbeat, ground (synth.)": dict(color="tab:green", lw=1.6, ls="-."),
}


def style(name):
    return STYLE.get(name, dict(color="tab:gray", lw=1.2, ls=":"))


def fig_policies(pols, out):
    t = np.linspace(0.0, 0.35, 701)
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for name, pol in pols.items():
        t0, t1 = pol.time_window
        tt = t[t <= min(t1, t[-1])]
        a = pol(np.maximum(tt, t0))
        ax.plot(tt, np.degrees(a), label=name, **style(name))
        if t0 > 0:
            ax.plot([t0], [math.degrees(pol(t0))], "o", ms=3, color=style(name)["color"])
    ax.axhline(90, color="0.6", lw=0.8)
    ax.text(0.005, 91, "vertical leg (past it: fell)", fontsize=8, color="0.4")
    ax.set_xlabel("time since apex t [s]")
    ax.set_ylabel("leg angle alpha [deg] (from ground ahead)")
    ax.set_title("Swing-leg policies at PAPER_PARAMS, apex 1.057 m, 1.5 m/s")
    ax.set_ylim(60, 112)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(out / "smm_policies.png", dpi=130)
    plt.close(fig)


def fig_next_apex(pols, out):
    hs = np.linspace(-0.2, 0.1, 241)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), sharey=True)
    for ax, ref in zip(axes, REFS):
        for name, pol in pols.items():
            err, _, _ = apex_error_over_ground(P, pol, Y0, V0, hs, ref)
            ax.plot(hs, err * 100, label=name, **style(name))
        ax.axhline(0, color="0.6", lw=0.8)
        ax.set_title(
            f'"{ref}": target {"absolute" if ref == "conserved" else "above landing ground"}', fontsize=10
        )
        ax.set_xlabel("landing ground height h [m] (start ground 0)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("apex-height error after one stride [cm]")
    axes[0].set_ylim(-20, 20)
    axes[1].legend(fontsize=7, loc="lower right")
    fig.suptitle("One stride from the target apex onto an unobserved ground change (gaps: the stride fails)", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "smm_next_apex.png", dpi=130)
    plt.close(fig)


def fig_return_map(pols, out):
    ys = np.linspace(0.95, 1.22, 271)
    fig, ax = plt.subplots(figsize=(6, 4.8))
    for name, pol in pols.items():
        rm = return_map(P, pol, ys, 0.0, system_energy=E_SYS)
        ax.plot(ys, rm.next_apex_height[:, 0], label=name, **style(name))
    ax.plot(ys, ys, color="0.6", lw=0.8, label="y_{i+1} = y_i")
    ax.axhline(Y0, color="0.8", lw=0.8)
    ax.set_xlabel("apex height y_i [m]")
    ax.set_ylabel("next apex height y_{i+1} [m]")
    ax.set_title(f"Flat-ground apex return map at E_sys = {E_SYS:.1f} J", fontsize=10)
    ax.set_ylim(0.95, 1.25)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(out / "smm_return_map.png", dpi=130)
    plt.close(fig)


def fig_stride(out):
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.4), sharey=True)
    for ax, h in zip(axes, (0.0, -0.06)):
        r = stride(P, Y0, V0, h, PAPER_POLICY, "ground", return_trajectory=True)
        tr = r.trajectory
        for ph, ls, lab in ((0, "-", "flight"), (1, "-", "stance"), (2, "--", "flight")):
            sel = tr.phase == ph
            ax.plot(tr.x[sel], tr.y[sel], ls, color="k" if ph != 1 else "tab:blue", lw=1.5, label=lab if ph < 2 else None)
        (xt, yt, _, _), to = r.touchdown_state, r.takeoff_state
        ax.plot([xt, tr.foot_x], [yt, h], color="tab:red", lw=1.2, label="leg at touchdown / take-off")
        ax.plot([to.x, tr.foot_x], [to.y, h], color="tab:red", lw=1.2)
        ax.plot([-0.15, 0.12, 0.12, 1.05], [0, 0, h, h], color="0.45", lw=2.5)
        ax.set_title(
            f"landing ground {h:+.2f} m: touchdown {r.touchdown_time:.3f} s at {math.degrees(r.touchdown_angle):.1f} deg,"
            f"\nnext apex {r.apex_height:.3f} m ({r.apex_height - h:.3f} m above it), {r.apex_speed:.3f} m/s",
            fontsize=9,
        )
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("y [m]")
    axes[0].legend(fontsize=8, loc="center right")
    fig.suptitle('One stride with PAPER_POLICY, "ground" reference (apex 1.057 m, 1.5 m/s)', fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "smm_stride.png", dpi=130)
    plt.close(fig)


def slope(pol):
    ys = []
    for dy in (-1e-3, 1e-3):
        y = Y0 + dy
        ys.append(stride(P, y, P.apex_speed_for_energy(E_SYS, y), 0.0, pol).apex_height)
    return (ys[1] - ys[0]) / 2e-3


def numbers(pols):
    lines = []
    fp = stride(P, Y0, V0, 0.0, PAPER_POLICY)
    lines.append(
        f"- fixed point of PAPER_POLICY on flat ground: apex {fp.apex_height:.6f} m (target {Y0} m, "
        f"{(fp.apex_height - Y0) * 1e3:+.3f} mm), speed {fp.apex_speed:.6f} m/s; touchdown at "
        f"t = {fp.touchdown_time:.4f} s, alpha = {math.degrees(fp.touchdown_angle):.3f} deg"
    )
    hs = np.array([-0.10, -0.05, -0.02, 0.02, 0.04])
    for ref in REFS:
        err, _, _ = apex_error_over_ground(P, PAPER_POLICY, Y0, V0, hs, ref)
        db = pols[f"ground-deadbeat, {ref} (synth.)"]
        err_db, _, _ = apex_error_over_ground(P, db, Y0, V0, hs, ref)
        cells = ", ".join(
            f"h = {h:+.2f} m: {e * 100:+.2f} cm" if np.isfinite(e) else f"h = {h:+.2f} m: fails"
            for h, e in zip(hs, err)
        )
        lines.append(f'- PAPER_POLICY, "{ref}", apex error after one stride: {cells}')
        grid = np.linspace(-0.1, 0.03, 131)
        e_db, _, _ = apex_error_over_ground(P, db, Y0, V0, grid, ref)
        lines.append(
            f'- ground-deadbeat "{ref}" policy at the same five heights: max |error| {np.nanmax(np.abs(err_db)) * 1e6:.2f} um; '
            f"over h in [-0.10, 0.03] m (131 heights): {np.nanmax(np.abs(e_db)) * 1e6:.2f} um; covered ground "
            f"[{db.ground_range_covered[0]:+.3f}, {db.ground_range_covered[1]:+.3f}] m; "
            f"fit residual {db.fit_residual:.1e} rad; cubic fit {np.array2string(db.polynomial_fit(3)[0], precision=4)}"
        )
    ap = pols["apex-deadbeat (synth.)"]
    t = np.linspace(0.06, 0.22, 161)
    t_low = np.linspace(ap.time_window[0], 0.06, 41)
    lines.append(
        f"- apex-deadbeat synthesis vs PAPER_POLICY: max |difference| {math.degrees(np.max(np.abs(ap(t) - PAPER_POLICY(t)))):.3f} deg "
        f"on [0.06, 0.22] s, {math.degrees(np.max(np.abs(ap(t_low) - PAPER_POLICY(t_low)))):.3f} deg on "
        f"[{ap.time_window[0]:.3f}, 0.06] s; cubic fit to its nodes {np.array2string(ap.polynomial_fit(3)[0], precision=4)} "
        f"(paper: [12.835 -2.9736 1.9343 1.1389])"
    )
    ys = np.linspace(0.96, 1.18, 45)
    rm = return_map(P, PAPER_POLICY, ys, 0.0, system_energy=E_SYS)
    nxt = rm.next_apex_height[:, 0]
    lines.append(
        f"- PAPER_POLICY flat-ground return map at E_sys = {E_SYS:.2f} J: next apex in "
        f"[{np.nanmin(nxt):.4f}, {np.nanmax(nxt):.4f}] m for apex heights 0.96-1.18 m"
    )
    for name, pol in pols.items():
        lines.append(f"- return-map slope dy_(i+1)/dy_i at the fixed point, {name}: {slope(pol):+.3f}")
    return "\n".join(lines)


def tolerance_table(pols, quick=False):
    n_long = 30 if quick else 100
    rows = [
        "| policy | energy reference | single step down | single step up | random terrain, 20 strides | "
        f"random terrain, {n_long} strides |",
        "|---|---|---|---|---|---|",
    ]
    for name, pol in pols.items():
        for ref in REFS:
            down = tolerated_step(P, pol, Y0, V0, ref, direction=-1, bracket=(0.0, 0.9))
            up = tolerated_step(P, pol, Y0, V0, ref, direction=+1, bracket=(0.0, 0.9))
            a20 = tolerated_amplitude(P, pol, Y0, V0, ref, n_strides=20, n_sequences=4, seed=0)
            along = tolerated_amplitude(P, pol, Y0, V0, ref, n_strides=n_long, n_sequences=4, seed=0)
            rows.append(
                f"| {name} | {ref} | {down * 100:.2f} % | {up * 100:.2f} % | +-{a20 * 100:.2f} % | +-{along * 100:.2f} % |"
            )
    return "\n".join(rows)


def update_docs(path: Path, blocks: dict[str, str]) -> None:
    text = path.read_text()
    for name, body in blocks.items():
        pattern = re.compile(rf"(<!-- smm_figures:{name} -->\n).*?(<!-- /smm_figures:{name} -->)", re.S)
        if not pattern.search(text):
            raise SystemExit(f"marker smm_figures:{name} not found in {path}")
        text = pattern.sub(lambda m: m.group(1) + body.rstrip("\n") + "\n" + m.group(2), text)
    path.write_text(text)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/figures", type=Path)
    ap.add_argument("--update-docs", type=Path, default=None)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    pols = build_policies()
    fig_policies(pols, args.out)
    fig_next_apex(pols, args.out)
    fig_return_map(pols, args.out)
    fig_stride(args.out)
    print(f"figures written to {args.out} ({time.perf_counter() - t0:.1f} s)")
    nums = numbers(pols)
    print(nums)
    table = tolerance_table(pols, quick=args.quick)
    print()
    print(table)
    print(f"\n(total {time.perf_counter() - t0:.1f} s)")
    if args.update_docs:
        update_docs(args.update_docs, {"numbers": nums, "table": table})
        print(f"updated {args.update_docs}")


if __name__ == "__main__":
    main()
