import os

import numpy as np
import pytest
from hypothesis import settings

# Hypothesis profiles. The default, "ci", is deterministic: the examples depend only on the test
# (derandomize), nothing is stored between runs (no .hypothesis database), no per-example deadline
# (the machine may be busy), and a failure prints the blob that reproduces it. "explore" draws new
# random examples on every run (use it, with --hypothesis-seed, to look for new failures); it
# shares no database between runs either. Select one with ATRIAS_HYPOTHESIS_PROFILE=explore or
# pytest's --hypothesis-profile=explore. Tests keep their own max_examples.
settings.register_profile("ci", derandomize=True, database=None, deadline=None, print_blob=True)
settings.register_profile("explore", derandomize=False, database=None, deadline=None, print_blob=True)
settings.load_profile(os.environ.get("ATRIAS_HYPOTHESIS_PROFILE", "ci"))


def _import_the_whole_library() -> None:
    """Import every atrias_pin module now, before any test runs.

    Hypothesis (>= 6.131) sometimes draws a constant found in the source of the *local* modules
    imported so far (for us: atrias_pin's, not the tests'), even with derandomize=True. Without
    this, the examples of a property test would depend on which other test files were collected and
    on what earlier tests imported lazily (measured: a pool of 0 constants for one file alone, 230
    with test_fourbar.py, 962 with test_sim.py and test_viz_cli.py), so running one test alone could
    draw other examples than the full suite. With every module imported first, the examples depend
    on the test and on the library's source only. Modules of missing optional extras are skipped.
    """
    import importlib
    import pkgutil

    import atrias_pin

    for info in pkgutil.walk_packages(atrias_pin.__path__, "atrias_pin."):
        if info.name.endswith("__main__"):
            continue
        try:
            importlib.import_module(info.name)
        except ImportError:  # an optional extra (viewer, Dask) that is not installed
            pass


_import_the_whole_library()


@pytest.fixture(scope="session")
def robot():
    from atrias_pin.model import load_robot

    return load_robot("paper")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


# ------------------------------------------------------------------------------ plant backends
def require_compiled_core():
    """Skip (or fail, with ATRIAS_REQUIRE_COMPILED=1 as in CI) when the compiled plant core is not
    built."""
    from atrias_pin.sim import compiled

    if compiled.available():
        return
    reason = f"the compiled plant core is not built ({compiled.unavailable_reason()})"
    if os.environ.get("ATRIAS_REQUIRE_COMPILED") == "1":
        pytest.fail(f"{reason}, and ATRIAS_REQUIRE_COMPILED=1")
    pytest.skip(reason)


@pytest.fixture(params=["python", "compiled"])
def backend(request, monkeypatch):
    """Run the test on both plant backends: every Plant it builds (directly or through simulate)
    takes its default backend from $ATRIAS_PLANT_BACKEND."""
    if request.param == "compiled":
        require_compiled_core()
    monkeypatch.setenv("ATRIAS_PLANT_BACKEND", request.param)
    return request.param


def frozen_symmetric_tiles(travel_radius, leg_length, amplitude, seed):
    """``symmetric_tiles`` as drawn before 2026-12-21 (heights from ``default_rng(seed)``, the stream
    the sensor noise uses; now the terrain draws from ``default_rng((seed, 1))``): the fixed
    terrains of regression tests whose outcomes were recorded on them."""
    import dataclasses

    from atrias_pin.sim.terrain import symmetric_tiles

    t = symmetric_tiles(travel_radius, leg_length, amplitude=amplitude, seed=seed)
    inner = np.random.default_rng(seed).uniform(-amplitude, amplitude, size=len(t.heights) - 2) * leg_length
    return dataclasses.replace(t, heights=(t.heights[0], *inner.tolist(), t.heights[-1]))
