"""The vector-width switch: what it reads, when it refuses, and that 512-bit vectors give the
reference solutions."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from riskmap import simd

AVX512 = "+64bit,+avx,+avx2,+avx512f,+fma"
AVX2 = "+64bit,+avx,+avx2,-avx512f,+fma"


def test_host_vector_bits_reads_the_feature_string() -> None:
    assert simd.host_vector_bits(AVX512) == 512
    assert simd.host_vector_bits(AVX2) == 256
    assert simd.host_vector_bits("+64bit,+sse2,-avx") == 128


def test_compiled_width_is_capped_unless_the_preference_is_off(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv(simd.CPU_FEATURES_ENV, AVX512)
    assert simd.compiled_vector_bits() == 256
    monkeypatch.setenv(simd.CPU_FEATURES_ENV, AVX512 + ",-prefer-256-bit")
    assert simd.compiled_vector_bits() == 512
    monkeypatch.setenv(simd.CPU_FEATURES_ENV, AVX2)
    assert simd.compiled_vector_bits() == 256


def test_too_late_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    """Once numba code is defined, the features are fixed: say so instead of doing nothing."""
    import riskmap.mppi  # noqa: F401  (defines numba functions)

    monkeypatch.delenv(simd.CPU_FEATURES_ENV, raising=False)
    assert simd.numba_target_exists()
    if simd.host_vector_bits() < 512:
        assert simd.use_wide_vectors() == simd.compiled_vector_bits()
        return
    with pytest.raises(ValueError, match="before any numba function is defined"):
        simd.use_wide_vectors()


WIDE_SCRIPT = """
import sys
sys.path.insert(0, {root!r})
from riskmap import simd
assert simd.use_wide_vectors() == 512
import numpy as np
from tests.mppi.reference_problem import solve_cases
np.savez({out!r}, **solve_cases())
"""


@pytest.mark.slow
def test_wide_vectors_give_the_reference_solutions(tmp_path: Path) -> None:
    """512-bit vectors (a fresh process: it compiles the kernel for them) solve the reference
    problems as before, to the reference tolerances."""
    if simd.host_vector_bits() < 512:
        pytest.skip("this CPU has no AVX-512")
    from .test_reference_outputs import REFERENCE, TOLERANCE

    root = str(Path(__file__).resolve().parents[2])
    out = tmp_path / "wide.npz"
    script = WIDE_SCRIPT.format(root=root, out=str(out))
    env_cache = {"NUMBA_CACHE_DIR": str(tmp_path / "numba-cache")}
    subprocess.run(
        [sys.executable, "-c", script], check=True, env={**os.environ, **env_cache}, timeout=600
    )
    reference, got = np.load(REFERENCE), np.load(out)
    for key in reference.files:
        rtol, atol = TOLERANCE[key.split("/")[0].split("_")[1]]
        np.testing.assert_allclose(got[key], reference[key], rtol=rtol, atol=atol, err_msg=key)


RESTART_SCRIPT = """
import sys
sys.path.insert(0, {root!r})
import riskmap.mppi  # defines numba functions: too late for use_wide_vectors() itself
from riskmap import simd
bits = simd.use_wide_vectors_or_restart()
print("width", bits, simd.compiled_vector_bits())
"""


@pytest.mark.slow
def test_too_late_restarts_the_command_with_wide_vectors(tmp_path: Path) -> None:
    """The `riskmap` command defines numba code before it parses --wide-vectors: it restarts."""
    if simd.host_vector_bits() < 512:
        pytest.skip("the host has no 512-bit vectors")
    root = str(Path(__file__).resolve().parents[2] / "src")
    script = tmp_path / "restart.py"
    script.write_text(RESTART_SCRIPT.format(root=root))
    env = {k: v for k, v in os.environ.items() if k != simd.CPU_FEATURES_ENV}
    done = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, env=env, check=True
    )
    assert done.stdout.split("\n")[:-1] == ["width 512 512"]
