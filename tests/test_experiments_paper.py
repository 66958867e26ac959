"""The paper's experiments: the reduced model of Fig. 4 against an independent integration, the
claims tables, bad names; the quick version of every experiment under the ``slow`` marker."""

import math

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.integrate import solve_ivp

from atrias_pin.cli import main
from atrias_pin.errors import AtriasValueError
from atrias_pin.experiments.paper import (EXPERIMENTS, ExperimentError, best_clearance, peak_torque_map,
                                          run_experiment)

M, G, L0, D, LS = 60.412, 5.900428, 1.037112, 0.1, 0.5


def _peak_by_integration(k, h):
    """The vertical spring-mass bounce integrated as an ODE from touchdown (y = l0, ydot = -sqrt(2 g
    h)) to the lowest point (an event), then the motor torque of the four-bar holding k (l0 - y) at
    that leg length, by the four-bar's geometry (segment angles), not by the closed form."""
    def f(t, s):
        y, v = s
        return [v, k * (L0 - y) / M - G]

    bottom = lambda t, s: s[1]  # noqa: E731
    bottom.terminal, bottom.direction = True, 1
    sol = solve_ivp(f, (0, 2), [L0, -math.sqrt(2 * G * h)], events=bottom, rtol=1e-11, atol=1e-12)
    y = sol.y_events[0][0][0]
    force = k * (L0 - y)
    hip_foot = y - D
    half_splay = math.acos(hip_foot / (2 * LS))  # each segment's angle from the leg axis
    # virtual work: a leg force F along the leg, and the two motors' torque tau each (no hip torque),
    # dL/drho = -l_s sin(rho/2): tau = F l_s sin(rho/2)
    return force * LS * math.sin(half_splay)


@pytest.mark.parametrize("k,h", [(5000.0, 0.0), (8820.0, 0.047), (12000.0, 0.02), (20000.0, 0.08)])
def test_reduced_fig4_model_against_an_ode(k, h):
    """Closed-form peak torque = ODE + geometry to 1e-7 relative (the ODE's tolerance)."""
    assert float(peak_torque_map(k, h)) == pytest.approx(_peak_by_integration(k, h), rel=1e-7)


def test_best_clearance_lies_on_its_contour_and_no_stiffness_does_better():
    """The returned point is on the 80 % line (1e-6 N m); a 10x finer stiffness grid around it
    finds its optimum within one coarse grid step (100 N/m) and no more than 0.1 mm more
    clearance; and the point is an interior maximum (both neighbours allow less)."""
    ks = np.linspace(3000.0, 30000.0, 271)  # 100 N/m apart
    k, h = best_clearance(0.8, 300.0, ks)
    assert float(peak_torque_map(k, h)) == pytest.approx(240.0, abs=1e-6)
    k_fine, h_fine = best_clearance(0.8, 300.0, np.linspace(k - 200.0, k + 200.0, 41))
    assert abs(k_fine - k) <= 100.0 and 0.0 <= h_fine - h < 1e-4
    assert best_clearance(0.8, 300.0, [k - 1000.0])[1] < h > best_clearance(0.8, 300.0, [k + 1000.0])[1]


def test_fig4_claims_table(tmp_path):
    r = run_experiment("fig4-stiffness-clearance", tmp_path / "f4", quick=True)
    assert (tmp_path / "f4" / "fig4.png").stat().st_size > 10_000
    claims = r.claims.set_index("claim")
    assert claims.loc["k0 maximising clearance on the 80 % line (N/m)", "paper"] == "8820"
    k = float(claims.loc["k0 maximising clearance on the 80 % line (N/m)", "ours"])
    assert 3000.0 < k < 30000.0
    assert (tmp_path / "f4" / "claims.md").read_text().count("|") > 20


def test_bad_names():
    with pytest.raises(ExperimentError, match=r"experiment = 'fig99': unknown; available: 'fig9-flat-300'"):
        run_experiment("fig99", "x")
    assert issubclass(ExperimentError, AtriasValueError)
    with pytest.raises(ExperimentError, match="quick = 'yes'"):
        run_experiment("fig4-stiffness-clearance", "x", quick="yes")
    r = CliRunner().invoke(main, ["reproduce", "fig99"])
    assert r.exit_code == 2 and "NAME = 'fig99': unknown" in r.output and "Traceback" not in r.output


@pytest.mark.slow
@pytest.mark.timeout(3600)
@pytest.mark.parametrize("name", list(EXPERIMENTS))
def test_quick_version_runs(name, tmp_path):
    """Each experiment's --quick version end to end: a claims table with the paper's column and
    ours filled, its figures written."""
    r = CliRunner().invoke(main, ["reproduce", name, "--quick", "--out", str(tmp_path / name),
                                  "--workers", "2", "--quiet"])
    assert r.exit_code == 0, r.output
    table = (tmp_path / name / "claims.md").read_text()
    assert "| claim | paper | ours |" in table
    assert "quick version, not comparable to the paper's number" in table  # said in the table itself
    import pandas as pd

    claims = pd.read_csv(tmp_path / name / "claims.csv")
    assert len(claims) >= 1 and claims["ours"].notna().all()
    figures = [line for line in table.splitlines() if line.startswith("figures: ")][0]
    for png in figures.removeprefix("figures: ").split(", "):
        assert (tmp_path / name / png).stat().st_size > 10_000, png


def test_tolerated_on_grid_is_the_last_amplitude_before_any_fall():
    """The layers claim reads the whole grid: a run that is not robust at a small amplitude ends it
    even when larger amplitudes are robust (our tiles are not monotonic), and an empty amplitude
    ends it too; first_failing is the other end of the bracket."""
    import pandas as pd

    from atrias_pin.experiments.paper import first_failing, tolerated_on_grid

    t = pd.DataFrame({"amplitude": [0.01, 0.01, 0.02, 0.02, 0.04, 0.04],
                      "robust": [True, True, True, False, True, True]})
    assert tolerated_on_grid(t, (0.01, 0.02, 0.04)) == 0.01
    assert first_failing(t, (0.01, 0.02, 0.04)) == 0.02
    t.loc[3, "robust"] = True
    assert tolerated_on_grid(t, (0.01, 0.02, 0.04)) == 0.04
    assert first_failing(t, (0.01, 0.02, 0.04)) == math.inf
    assert tolerated_on_grid(t, (0.01, 0.02, 0.03, 0.04)) == 0.02
    assert first_failing(t, (0.01, 0.02, 0.03, 0.04)) == 0.03
    t.loc[0, "robust"] = False
    assert tolerated_on_grid(t, (0.01, 0.02, 0.04)) == 0.0
    assert first_failing(t, (0.01, 0.02, 0.04)) == 0.01


def test_within_fraction_reads_the_grid_brackets():
    """The 80 % claim from the brackets [tolerated, first failing): decided only when the whole
    range of the ratio is on one side of 0.8."""
    from atrias_pin.experiments.paper import within_fraction

    assert within_fraction((0.08, 0.12), (0.08, 0.12)) == ("undecided on this grid", 0.08 / 0.12, 0.12 / 0.08)
    assert within_fraction((0.20, 0.25), (0.20, 0.25))[0] == "yes"  # 0.2 / 0.25 = 0.8
    assert within_fraction((0.02, 0.04), (0.25, 0.30)) == ("no", 0.02 / 0.30, 0.04 / 0.25)
    assert within_fraction((0.30, math.inf), (0.20, 0.25))[0] == "yes"
    assert within_fraction((0.08, 0.12), (0.20, math.inf)) == ("no", 0.0, 0.12 / 0.20)
    assert within_fraction((0.08, 0.12), (0.12, math.inf))[0] == "undecided on this grid"
    assert within_fraction((0.0, 0.02), (0.0, 0.02))[0] == "undecided on this grid"


def test_layers_smm_rows_on_the_papers_tiles(tmp_path, monkeypatch):
    """The layers experiment's SMM systems run smm.profile_run on the paper's tiles (evaluation
    seeds, the experiment's grid) and its table has a robust-runs row per amplitude with its
    interval, a tolerated-amplitude row per system and the 80 % rows; the robot systems are left
    out here (the slow quick test runs them)."""
    import atrias_pin.experiments.paper as paper

    # every robot system stood in for by the SMM on its gait, under its own label (the comparisons need them)
    monkeypatch.setattr(paper, "LAYER_SYSTEMS", tuple(s if s.kind == "smm" else paper.LayerSystem(s.label, "smm", s.gait)
                                                      for s in paper.LAYER_SYSTEMS))
    r = run_experiment("layers", tmp_path / "l", quick=True)
    claims = r.claims.set_index("claim")
    row = claims.loc["robust runs, SMM alone, fig9 polynomial, A = 0.04"]
    assert row["ours"] == "1 of 1 (95 % interval 3-100 %)" and "seeds 10000-10000" in row["note"]
    assert claims.loc["tolerated amplitude, SMM alone, fig10 family", "ours"].startswith("0.04")
    assert claims.loc["ATRIAS SEA 700 N m, fig10 gait within 80 % of SMM alone, fig10 family", "paper"] == "yes"
    assert (tmp_path / "l" / "layers.png").stat().st_size > 10_000
    assert set(r.runs["seed"]) == {10000} and r.runs["robust"].all()


def test_tile_experiments_report_the_smm_alone_on_their_tiles():
    """The tile experiments' claims carry the spring-mass model with the experiment's gait on the
    same seeds' tiles (atrias_pin.smm.profile_run): the paper's polynomial (fig9) at 4 % of the paper's
    tiles runs (2 seeds x 10 s); on our earlier symmetric tiles at +-20 % of l0 with the fig10 gait
    the deadbeat family runs too; the paper's polynomial there failed every seed within 10 s
    (measured at 2.2-8.0 s, docs/results.md), the row says when a run fails."""
    from dataclasses import replace

    from atrias_pin.experiments.paper import _smm_on_tiles

    row = _smm_on_tiles(EXPERIMENTS["terrain-4pct-300"], (0, 1), 10.0).iloc[0]
    assert row["claim"] == "the SMM alone on the same tiles: runs without a fall"
    assert row["ours"].startswith("2 of 2 (95 % interval") and row["note"].endswith("no fall") and "gait 'fig9'" in row["note"]
    old = replace(EXPERIMENTS["fig10-tiles-20pct-700-symmetric"], gait="fig9")
    row = _smm_on_tiles(old, (0, 1, 2), 10.0).iloc[0]
    assert row["ours"].startswith("0 of 3") and "fails at" in row["note"]
