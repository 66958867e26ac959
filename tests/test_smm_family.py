"""Deadbeat policy families, gaits and the paper's tiles (layer 1 on the paper's terrain).

Every check runs the exact stride (:func:`atrias_pin.smm.stride`, DOP853 at 1e-12) or the flat-ground
return map, which are independent of the synthesis (batched RK4 root finding); tolerances are stated
where they are used.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from atrias_pin.smm import (PAPER_PARAMS, PAPER_POLICY, DeadbeatFamily, GaitError,
                            deadbeat_family, deadbeat_policy, gait, profile_run, return_map, stride,
                            terrain_run, tolerated_profile_amplitude)
from atrias_pin.smm.gaits import GAIT_DIR, _load


@pytest.fixture(scope="module")
def fig10():
    return gait("fig10")


def _exact_next_apex(params, policy, y, e_sys, h=0.0):
    """Next apex above the landing ground from an apex y at energy e_sys (exact stride, "ground")."""
    v = math.sqrt(2.0 * (e_sys / params.mass - params.gravity * y))
    r = stride(params, y, v, h, policy, "ground", system_energy=e_sys)
    assert r.ok, r.reason
    return r.apex_height - h


def test_fig10_family_is_stable_on_flat_ground(fig10):
    """The shipped fig10 family's return-map multiplier, by the exact stride from +-5 mm apex errors:
    well below 1 in magnitude. Bound 0.05: the members are 2 cm apart and their linear interpolation
    leaves at most ~1.4e-4 m of apex error (measured), which is a slope of a few 1e-2 at most."""
    fam, p = fig10.policy, fig10.params
    e = fig10.system_energy
    lo = _exact_next_apex(p, fam, fig10.apex_height - 5e-3, e)
    hi = _exact_next_apex(p, fam, fig10.apex_height + 5e-3, e)
    slope = (hi - lo) / 1e-2
    assert abs(slope) < 0.05
    assert abs(fam.multiplier() - slope) < 0.05  # the family's own (batched) figure agrees


def test_the_papers_polynomial_is_stable_on_flat_ground():
    """fig9's policy (the paper's polynomial): the flat-ground return map at E_sys has slope ~0
    (docs/smm.md: +0.006); |slope| < 0.1 from a central difference of +-1 cm."""
    g = gait("fig9")
    rm = return_map(g.params, g.policy, [g.apex_height - 0.01, g.apex_height + 0.01], 0.0,
                    system_energy=g.system_energy)
    slope = float(np.diff(rm.next_apex_height[:, 0])[0] / 0.02)
    assert abs(slope) < 0.1


def test_the_registry_deadbeat_policy_is_a_stable_family():
    """``--policy deadbeat`` (atrias_pin.resolve) is the deadbeat family of the paper's target: its
    flat-ground multiplier is below 1 in magnitude (measured +0.005; bound 0.05 as for fig10), where
    the single ground-deadbeat alpha(t) it replaced had +1.46."""
    from atrias_pin.resolve import _deadbeat_policy

    fam = _deadbeat_policy()
    assert isinstance(fam, DeadbeatFamily)
    assert abs(fam.multiplier()) < 0.05


def test_family_runs_1000_flat_strides(fig10):
    """1000 flat strides from the target apex: none falls and the apex stays at the target (the
    round-off does not grow: 1e-6 m is a thousand times the batched integrator's error)."""
    run = terrain_run(fig10.params, fig10.policy, fig10.apex_height, fig10.apex_speed, 0.0, n_strides=1000,
                      energy_reference="ground")
    assert run.strides_survived[0] == 1000
    assert np.nanmax(np.abs(run.apex_heights - fig10.apex_height)) < 1e-6


def test_single_ground_deadbeat_policy_is_unstable_whatever_its_range():
    """The theory behind the family: every ground-deadbeat alpha(t) of a gait shares the gait's
    multiplier d y_next / d y = dPhi/dv dv/dy (only the speed error is left), so two policies of the
    same gait synthesized over different ground ranges have the same slope (to 2 %, the difference of
    their splines) and it exceeds 1 at the paper's gait (1.53 in docs/smm.md)."""
    y, v = 1.057112, 1.5
    e = PAPER_PARAMS.apex_energy(y, v)
    slopes = []
    for rng in ((-0.25, 0.04), (-0.1, 0.02)):
        pol = deadbeat_policy(PAPER_PARAMS, y, v, rng, "ground")
        rm = return_map(PAPER_PARAMS, pol, [y - 1e-3, y + 1e-3], 0.0, system_energy=e, energy_reference="ground")
        slopes.append(float(np.diff(rm.next_apex_height[:, 0])[0] / 2e-3))
    assert slopes[0] > 1.2 and slopes[1] > 1.2
    assert abs(slopes[0] - slopes[1]) < 0.02 * slopes[0]


def test_family_is_deadbeat_for_ground_changes_and_apex_errors(fig10):
    """From the target apex onto grounds between nodes, and from off-target apexes (between members)
    onto a ground change, the exact stride returns to the target apex above the landing ground:
    within 1e-5 m at the target member up to 2.5 cm below its highest covered ground, 0.155 m (spline
    interpolation between ground nodes 6.5 mm apart; measured 2.1e-6 at 0.13 m, 1e-10 below 0.04 m),
    within 5e-4 m between members (linear interpolation across 2 cm; measured 1.2e-4 at most)."""
    p, fam, e = fig10.params, fig10.policy, fig10.system_energy
    for h in (-0.213, -0.071, 0.033, 0.118, 0.13):
        assert abs(_exact_next_apex(p, fam, fig10.apex_height, e, h) - fig10.apex_height) < 1e-5
    for y, h in ((1.05, 0.05), (1.23, -0.12), (1.171, 0.1)):
        assert abs(_exact_next_apex(p, fam, y, e, h) - fig10.apex_height) < 5e-4


def test_shipped_family_equals_a_fresh_synthesis(fig10):
    """The cached fig10 family (``fig10_family.npz``) is what the synthesis gives today (1e-9 rad: the
    same deterministic numpy code; a stale cache would differ by far more)."""
    fresh = deadbeat_family(fig10.params, fig10.apex_height, fig10.apex_speed, (-0.30, 0.22), (0.95, 1.39),
                            apex_step=0.02, clearance=0.202, n_ground=81)
    cached = fig10.policy
    assert np.allclose(fresh.member_apex, cached.member_apex)
    t = np.linspace(0.0, 0.3, 61)
    for y in (0.97, 1.146, 1.2, 1.33):
        a, b = fresh.for_apex(y), cached.for_apex(y)
        tt = t[(t >= max(a.time_window[0], b.time_window[0])) & (t <= min(a.time_window[1], b.time_window[1]))]
        assert np.max(np.abs(a(tt) - b(tt))) < 1e-9


def test_family_clears_the_highest_tile_at_the_apex(fig10):
    """With clearance 0.202 m the target member's foot is at 0.202 m above the take-off ground at
    the apex (geometry: y - l0 sin alpha(0)), so the paper's highest tile (0.192 m) is not met below
    its top at the apex."""
    p, fam = fig10.params, fig10.policy
    member = fam.for_apex(fig10.apex_height)
    foot = fig10.apex_height - p.rest_length * math.sin(float(member(0.0)))
    assert foot == pytest.approx(0.202, abs=1e-6)


def test_fig10_runs_30_s_on_the_papers_tiles_at_20_percent(fig10, robot):
    """One seed of the Done-when count (16 of 16 on seeds 0-15, docs/smm.md): 30 s of the paper's
    tiles at A = 0.20 with the SMM alone."""
    from atrias_pin.sim.terrain import random_tiles

    r = profile_run(fig10.params, fig10.policy, random_tiles(robot.travel_radius, amplitude=0.2, seed=3),
                    fig10.apex_height, fig10.apex_speed, 30.0, energy_reference="ground")
    assert r.completed, r.reason
    # most strides land on a ground change the family returns deadbeat; the others (steps up past the
    # covered range, strides that met a riser) land off target and the next stride corrects them
    error = np.abs(r.apex_heights - r.grounds - fig10.apex_height)
    assert np.median(error) < 1e-3 and np.mean(error < 1e-3) > 0.6


def test_tolerated_profile_amplitude_reads_the_grid_conservatively():
    """A made-up terrain: a single step of the amplitude's height at x = 3 m. The paper's gait runs
    over 1 and 2 cm steps and falls at a 0.9 m one; the grid reading stops at the first failure."""

    class Step:
        def __init__(self, h):
            self.h = h

        def height(self, x):
            return np.where(np.asarray(x) >= 3.0, self.h, 0.0) if np.ndim(x) else (self.h if x >= 3.0 else 0.0)

    best, done = tolerated_profile_amplitude(PAPER_PARAMS, PAPER_POLICY, 1.057112, 1.5, lambda a, s: Step(a),
                                             [0.0, 0.01, 0.9, 0.02], [0, 1], duration=4.0)
    assert best == 0.02 and done == {0.0: 2, 0.01: 2, 0.02: 2, 0.9: 0}


def test_gaits_load_with_their_numbers(fig10):
    g9 = gait("fig9")
    assert g9.policy is PAPER_POLICY and g9.energy_reference == "conserved"
    assert g9.system_energy == pytest.approx(444.778, abs=1e-3)
    assert isinstance(fig10.policy, DeadbeatFamily) and fig10.energy_reference == "ground"
    assert (fig10.apex_height, fig10.apex_speed, fig10.params.stiffness) == (1.146, 2.467, 8820.0)


def test_gait_errors_are_named(tmp_path):
    with pytest.raises(GaitError, match=r"gait = 'fig12': unknown; allowed: 'fig10', 'fig9'"):
        gait("fig12")
    with pytest.raises(GaitError, match="no such file"):
        gait(tmp_path / "none.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[model]\nmass = 60\n")
    with pytest.raises(GaitError, match=r"missing the \[target\] table"):
        gait(bad)
    text = (GAIT_DIR / "fig10.toml").read_text()
    conserved = tmp_path / "c.toml"
    conserved.write_text(text.replace('energy_reference = "ground"', 'energy_reference = "conserved"'))
    with pytest.raises(GaitError, match="needs energy_reference = 'ground'"):
        gait(conserved)
    low = tmp_path / "low.toml"  # the foot would start inside the ground: no deadbeat member
    low.write_text(text.replace("apex_height = 1.146", "apex_height = 0.9").replace(
        "apex_range = [0.95, 1.39]", "apex_range = [0.85, 0.95]").replace('cache = "fig10_family.npz"', ""))
    with pytest.raises(GaitError, match="cannot be synthesized"):
        gait(low)
    kind = tmp_path / "k.toml"
    kind.write_text(text.replace('kind = "deadbeat_family"', 'kind = "magic"'))
    with pytest.raises(GaitError, match="kind = 'magic' is unknown"):
        gait(kind)
    _load.cache_clear()


def test_users_gait_file_with_a_polynomial(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text((GAIT_DIR / "fig9.toml").read_text().replace(
        'kind = "paper"', 'kind = "polynomial"\ncoefficients = [12.835, -2.9736, 1.9343, 1.1389]\n'
                          'switch_time = 0.33124891\nfinal_angle_deg = 110.0'))
    g = gait(path)
    t = np.linspace(0.0, 0.4, 9)
    assert np.allclose(g.policy(t), PAPER_POLICY(t), atol=1e-7)


# ------------------------------------------------------------------------------- the paper's tiles
def test_papers_tiles_follow_the_sim2015_definition():
    from atrias_pin.sim.terrain import PAPER_TILE_LEG_LENGTH, random_tiles

    R = 2.0235
    lap, tile = 2 * math.pi * R, R * math.pi / 6
    for seed in range(5):
        t = random_tiles(R, amplitude=0.2, seed=seed, flat_start=2.0, laps=3)
        x = 2.0 + tile * (np.arange(12) + 0.5)
        h = t.height(x)
        assert h.max() == 0.2 * PAPER_TILE_LEG_LENGTH and h.min() >= 0.0     # highest exactly 0.192 m
        assert np.unique(h).size == 12                                       # 12 tiles a lap
        assert np.array_equal(t.height(x + lap), h) and np.array_equal(t.height(x + 2 * lap), h)
        assert np.all(t.height(np.linspace(-1.0, 1.99, 50)) == 0.0)          # level start, 1 m behind too
        steps = np.diff(t.height(2.0 + tile * (np.arange(36) + 0.5)))
        assert np.max(np.abs(steps)) <= 0.2 * PAPER_TILE_LEG_LENGTH          # ground changes within +-A
    # the draws are those of default_rng((seed, 1)), scaled: a stream apart from the noise's default_rng(seed)
    u = np.random.default_rng((7, 1)).uniform(0.0, 1.0, 12)
    t = random_tiles(R, amplitude=0.1, seed=7)
    assert np.allclose(t.height(2.0 + tile * (np.arange(12) + 0.5)), 0.096 * u / u.max(), rtol=0, atol=1e-15)


def test_symmetric_tiles_keep_the_old_definition():
    """Heights uniform in [-A, A] l0, drawn from the terrain's own stream default_rng((seed, 1)),
    apart from the sensor noise's default_rng(seed)."""
    from atrias_pin.sim.terrain import PAPER_REST_LENGTH, symmetric_tiles

    t = symmetric_tiles(2.0235, PAPER_REST_LENGTH, amplitude=0.2, seed=0)
    u = np.random.default_rng((0, 1)).uniform(-0.2, 0.2, size=len(t.heights) - 2) * PAPER_REST_LENGTH
    assert np.allclose(t.heights[1:-1], u)
    assert min(t.heights) < 0.0 and t.kind == "symmetric-tiles"
