"""``warm_up``: run a system once when it is built, so that its first real-time period
does not compile.

A LeafSystem whose calculations call the model's compiled kernels (``vdscsm_drake.
compiled``) would otherwise compile them, or load them from numba's disk cache (about a
second), in its first period: on the prototype that is a cycle late by far more than the
CAN loop's deadline, and a latched fault. Running the system once on a scratch context, in
the same calls that the simulator makes, compiles the very specializations that the run
uses.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem


def warm_up(system: LeafSystem, *, inputs: dict[str, np.ndarray]) -> None:
    """Evaluates every output port of ``system`` and its unique periodic discrete update
    (if it has discrete state) once, on a scratch context with every input port fixed to
    ``inputs[name]``."""
    context = system.CreateDefaultContext()
    for name, value in inputs.items():
        system.GetInputPort(name).FixValue(context, np.asarray(value, dtype=float))
    if context.num_discrete_state_groups():
        system.EvalUniquePeriodicDiscreteUpdate(context)
    for index in range(system.num_output_ports()):
        system.get_output_port(index).Eval(context)
