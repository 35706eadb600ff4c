"""The progress callback that the slow computations accept (``progress=``).

They call ``progress(done, total)`` as they go, in a unit of their own: simulated seconds
(``systems.simulation``), path samples (the aperture plan), starts tried (the statics IK),
bytes of a CAN log read (``systems.lab_logs.replay``). The command line prints it on
standard error (``vdscsm_drake.cli.common.ProgressLine``).
"""

from collections.abc import Callable

Progress = Callable[[float, float], None]  # (done, total)
