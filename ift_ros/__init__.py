"""ift-ros: testbed emulator and IFT tuner for high-precision motion stages.

Every process that imports ift-ros computes with one BLAS thread. OpenBLAS splits a long dot product (``e @ e``
over a trace of more than 1e4 samples) between its threads and sums the parts, so its last bits depend on how many
threads it runs, which is the machine's core count unless told otherwise; a placement or a refinement whose
argument is fixed only loosely along a flat direction (the integrator's corner) carries that difference to the
parameters (0.15 relative on ``fi_hz`` between one and two threads, ``scripts/placement_rounding.py`` and
docs/reproducibility.md). With one thread, the graph's tuner, an offline campaign and ``ift-ros retune`` sum alike
on every machine with the same BLAS kernel. The core's products are of a few parameters over long traces, where
the threads gain nothing that matters. ``OPENBLAS_NUM_THREADS`` and its kin are set before NumPy loads BLAS (and
inherited by the nodes this process starts); if it was loaded before, ``threadpoolctl`` limits it in place.
"""

import os as _os

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ[_name] = "1"

import numpy as _np  # noqa: E402  (loads BLAS under the variables above)
from threadpoolctl import threadpool_limits as _threadpool_limits  # noqa: E402

_threadpool_limits(limits=1, user_api="blas")
del _np
