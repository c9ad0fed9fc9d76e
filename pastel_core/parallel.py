"""Numba's threading layer, chosen once for every parallel kernel of pastel
(the panorama build, the fused compositor): import this module before a
kernel compiles.

OpenMP first: it is thread-safe (Prefect runs tasks in threads, unlike the
workqueue layer), and it skips the TBB attempt, which warns when the
installed TBB is older than Numba needs. ``NUMBA_THREADING_LAYER`` or
``NUMBA_THREADING_LAYER_PRIORITY`` in the environment still decide.
"""

import os

import numba

if "NUMBA_THREADING_LAYER" not in os.environ and "NUMBA_THREADING_LAYER_PRIORITY" not in os.environ:
    numba.config.THREADING_LAYER_PRIORITY = ["omp", "tbb", "workqueue"]
