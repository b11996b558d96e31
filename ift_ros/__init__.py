"""ift-ros: testbed emulator and IFT tuner for high-precision motion stages.

Every process that imports ift-ros computes with one BLAS thread. OpenBLAS splits a long dot product (``e @ e``
over a trace of more than 1e4 samples) between its threads and sums the parts, so its last bits depend on how many
threads it runs, which is the machine's core count unless told otherwise; an optimiser's argument along a flat
direction carries such a difference far (an offline autotune of ``modal_stage_noncollocated`` under one and under
two threads: ``fi_hz`` 0.0100 against 0.0085). With one thread, the graph's tuner, an offline campaign and
``ift-ros retune`` sum alike on every machine with the same BLAS kernel (docs/reproducibility.md). The threads
gain nothing here either: the core's products are of a few parameters over long traces, and on two cores the
placement of ``modal_stage_noncollocated`` took 12.4 s of CPU (6.9 s wall) with two threads, 4.9 s with one.
``OPENBLAS_NUM_THREADS`` and its kin are set before NumPy loads BLAS (and inherited by the nodes this process
starts); if it was loaded before, ``threadpoolctl`` limits it in place.
"""

import os as _os

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ[_name] = "1"

import numpy as _np  # noqa: E402  (loads BLAS under the variables above)
from threadpoolctl import threadpool_limits as _threadpool_limits  # noqa: E402

_threadpool_limits(limits=1, user_api="blas")
del _np
