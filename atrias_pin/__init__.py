"""atrias-pin: the ATRIAS biped on its boom in Pinocchio, its spring-mass model policies, the paper's
controller and a simulator ("Robust Spring Mass Model Running for a Physical Bipedal Robot").

Subpackages: ``model`` (URDF, Pinocchio, eq. 4 terms), ``smm`` (spring-mass model, numpy/scipy only),
``control``, ``sim``, ``logs``, ``viz``, ``experiments``. ``load_robot`` is re-exported here.

Simulating: ``atrias_pin.sim.simulate(robot, controller, ...)`` runs a controller and writes a run
directory; ``atrias_pin.sim.Simulator`` is the same simulation one control period at a time for your
own loop (``measurement()``, ``step(command)``, ``state`` / ``set_state``, ``energy()``, ``done``,
an optional run directory), e.g.::

    sim = Simulator(atrias_pin.load_robot(), "tiles", seed=3, duration=5.0)
    while not sim.done:
        sim.step(my_controller(sim.measurement()))
"""

__version__ = "0.1.0"

# the name resolver the simulator uses (atrias_pin.names): above sim and control, light to import
from . import resolve as _resolve  # noqa: E402,F401


def load_robot(preset="paper", urdf=None):
    """Load ATRIAS on its boom; see :func:`atrias_pin.model.load_robot`."""
    from .model import load_robot as _load

    return _load(preset, urdf)
