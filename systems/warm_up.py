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
    """Evaluates every output port of ``system`` and its updates once, on a scratch context
    with every input port fixed to ``inputs[name]``: its forced unrestricted updates, twice (a
    system with a periodic unrestricted update declares it as a forced one too) and its
    unique periodic discrete update, if it has them."""
    context = system.CreateDefaultContext()
    for name, value in inputs.items():
        system.GetInputPort(name).FixValue(context, np.asarray(value, dtype=float))
    for _ in range(2):  # the first update may take another branch than the steady ones
        system.CalcForcedUnrestrictedUpdate(context, context.get_mutable_state())
    if system.GetUniquePeriodicDiscreteUpdateAttribute() is not None:
        system.EvalUniquePeriodicDiscreteUpdate(context)
    for index in range(system.num_output_ports()):
        system.get_output_port(index).Eval(context)
