"""The SIMD width numba compiles the MPPI kernel for, and the switch to 512-bit vectors.

The fused kernel (``kernel.py``) is written as lane loops LLVM vectorizes. On Intel cores with
AVX-512, LLVM still prefers 256-bit vectors (its ``prefer-256-bit`` tuning, for the clock drop
512-bit instructions once caused), so by default the kernel runs 8 float32 lanes per
instruction. numba has no per-function switch: the width is a property of numba's CPU target,
fixed when the first numba function of the process is *decorated* (importing ``riskmap.mppi``
does it). ``use_wide_vectors()``, called before that (this module imports no numba code), turns
the preference off through numba's documented ``NUMBA_CPU_FEATURES``, so every numba function
of the process, the MPPI kernel among them, may use 16-lane (512-bit) vectors.

Results: the kernel's per-sample arithmetic is elementwise and not reassociated, so a wider
vector computes the same bits; the weighted means (reductions) may sum in another order, a
float rounding difference (tested in a subprocess against the default width).
"""

from __future__ import annotations

import os
import sys

CPU_FEATURES_ENV = "NUMBA_CPU_FEATURES"
"""numba's variable for the CPU features it compiles for (numba's own interface)."""
PREFER_256 = "prefer-256-bit"
"""LLVM's x86 tuning feature that caps auto-vectorization at 256-bit vectors."""


def host_features() -> str:
    """LLVM's feature string of this CPU ('+avx2,+avx512f,...')."""
    import llvmlite.binding as llvm

    return str(llvm.get_host_cpu_features().flatten())


def host_vector_bits(features: str | None = None) -> int:
    """The widest float vector the CPU has [bits]: 512 (AVX-512F), 256 (AVX) or 128."""
    flags = set((features if features is not None else host_features()).split(","))
    if "+avx512f" in flags:
        return 512
    if "+avx" in flags:
        return 256
    return 128


def compiled_vector_bits() -> int:
    """The vector width [bits] numba's code uses in this process: the CPU's widest, capped at 256
    unless the features numba compiles for turn ``prefer-256-bit`` off (``use_wide_vectors``).

    LLVM's default cap holds on the Intel AVX-512 cores it tunes that way (Skylake-SP to
    Sapphire Rapids); on other AVX-512 cores the cap may not apply and this reads low.
    """
    features = os.environ.get(CPU_FEATURES_ENV) or host_features()
    widest = host_vector_bits(features)
    if widest == 512 and f"-{PREFER_256}" not in features.split(","):
        return 256
    return widest


def numba_target_exists() -> bool:
    """Whether numba's CPU target exists in this process (after which its features are fixed:
    the first ``numba.njit`` decoration creates it)."""
    from numba.core.registry import cpu_target

    return "_toplevel_target_context" in vars(cpu_target)


def wide_features(features: str) -> str:
    """The feature string ``features`` with ``prefer-256-bit`` turned off."""
    kept = ",".join(f for f in features.split(",") if f.lstrip("+-") != PREFER_256)
    return f"{kept},-{PREFER_256}"


def use_wide_vectors() -> int:
    """Let numba use the CPU's widest vectors (512-bit with AVX-512); returns the width [bits].

    Must run before any numba function is defined in this process, so before ``riskmap.mppi``
    or any other numba code is imported (ValueError after).
    Sets ``NUMBA_CPU_FEATURES`` to the host's features without ``prefer-256-bit``; child
    processes inherit it. A CPU without AVX-512 is left as it is.
    """
    from numba.core import config

    features = host_features()
    if host_vector_bits(features) < 512:
        return compiled_vector_bits()
    wide = wide_features(features)
    if os.environ.get(CPU_FEATURES_ENV) == wide:
        return 512
    if numba_target_exists():
        raise ValueError(
            "use_wide_vectors() must run before any numba function is defined in this process "
            "(numba's CPU features are fixed by then): call it before importing riskmap.mppi, or "
            "set "
            f"{CPU_FEATURES_ENV}={wide} in the environment"
        )
    os.environ[CPU_FEATURES_ENV] = wide
    config.reload_config()
    return 512


def use_wide_vectors_or_restart() -> int:
    """``use_wide_vectors()``, or, where numba code is already defined in this process (the
    ``riskmap`` command imports some before it parses its arguments), the same command started
    again (``os.execv`` of ``sys.orig_argv``) with ``NUMBA_CPU_FEATURES`` set, which does not
    return; the restarted process finds the variable set and goes on. Returns the width [bits].
    """
    try:
        return use_wide_vectors()
    except ValueError:
        os.environ[CPU_FEATURES_ENV] = wide_features(host_features())
        os.execv(sys.executable, list(sys.orig_argv))
