"""nereis: simulation and control of undulatory robots, from Python.

Planar chains of rigid links that crawl and swim by travelling body waves (the model of
Sfakiotakis and Tsakiris, "Polychaete-like undulatory robotic locomotion in unstructured
substrates"), computed in Rust. SI units throughout (m, s, kg, N, W, rad); names that end in
``_deg`` are degrees.

* :class:`Scenario` -- robot, contact law, gait, model; ``from_file``, ``from_dict``,
  ``simulate()`` -> :class:`SimulationResult` (names of ``nereis simulate --json``'s keys).
* :func:`sweep` -- a grid over a scenario, in parallel in Rust with the GIL released; a dict
  of numpy columns named like the sweep CSV's.
* :class:`FrictionLaw`, :func:`presets` -- the force laws on arrays of velocities.
* :class:`Gait` -- joint angles and derivatives on arrays of times.
* :class:`Simulation` -- a run advanced step by step whose gait can be changed in between.
* :class:`ServoEncoder` -- joint angles to the bytes of the Pololu servo controllers.
"""

from ._nereis import (
    FrictionLaw,
    Gait,
    Scenario,
    ServoEncoder,
    Simulation,
    SimulationResult,
    Trajectory,
    __version__,
    presets,
    sweep,
)

__all__ = [
    "FrictionLaw",
    "Gait",
    "Scenario",
    "ServoEncoder",
    "Simulation",
    "SimulationResult",
    "Trajectory",
    "__version__",
    "presets",
    "sweep",
]
