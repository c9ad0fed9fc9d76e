"""Numba's threading layer and vector width, chosen once for every kernel of
pastel (the panorama build, the fused projection, compositor and SSIM):
import this module before a kernel compiles.

OpenMP first: it is thread-safe (Prefect runs tasks in threads, unlike the
workqueue layer), and it skips the TBB attempt, which warns when the
installed TBB is older than Numba needs. ``NUMBA_THREADING_LAYER`` or
``NUMBA_THREADING_LAYER_PRIORITY`` in the environment still decide.

512-bit vectors: on a CPU with AVX-512, LLVM's default tuning still
vectorises with 256-bit registers (``prefer-256-bit``); the compositor's
pixel loops run about 1.7x faster with 512-bit ones, so the host's features
are taken with that preference turned off. Results do not change: without
fast-math, a vector's width changes no rounding. ``NUMBA_CPU_FEATURES`` in
the environment still decides. This must happen before the first kernel
compiles (Numba fixes its target machine then); cached kernels are keyed on
the features, so a cache built under other features is not reused.
"""

import os

import llvmlite.binding as llvm
import numba

if "NUMBA_THREADING_LAYER" not in os.environ and "NUMBA_THREADING_LAYER_PRIORITY" not in os.environ:
    numba.config.THREADING_LAYER_PRIORITY = ["omp", "tbb", "workqueue"]

if "NUMBA_CPU_FEATURES" not in os.environ:
    _host = llvm.get_host_cpu_features().flatten()
    if "+avx512f" in _host.split(","):
        numba.config.CPU_FEATURES = _host + ",-prefer-256-bit"
