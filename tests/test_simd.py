"""4-lane vectors in kernels (ahrskit._simd): lane by lane the bits of the scalar code."""

import os
import subprocess
import sys

import numpy as np

from ahrskit._fastmath import fma
from ahrskit._jit import njit
from ahrskit._simd import v4_add, v4_fma, v4_load, v4_of, v4_scale, v4_store, v4_sub


@njit(error_model="numpy", cache=False)
def _lanes(b, lam, s):
    """Each operation once, results stored side by side in ``out`` (24 floats)."""
    out = np.zeros(32)
    u, v = v4_load(b, 1), v4_load(b, 5)  # unaligned offsets on purpose
    v4_store(out, 0, v4_fma(lam, u, v))
    v4_store(out, 4, v4_scale(u, s))
    v4_store(out, 8, v4_add(u, v))
    v4_store(out, 12, v4_sub(u, v))
    v4_store(out, 17, v4_of(b[0], b[1], b[2], b[3]))
    return out


@njit(error_model="numpy", cache=False)
def _scalar_lanes(b, lam, s):
    out = np.zeros(32)
    for i in range(4):
        u, v = b[1 + i], b[5 + i]
        out[i] = fma(lam, u, v)
        out[4 + i] = u * s
        out[8 + i] = u + v
        out[12 + i] = u - v
        out[17 + i] = b[i]
    return out


@njit(error_model="numpy", cache=False)
def _accumulate(b, lam):
    """Σ_m lam[m] b[4m:4m+4] in fused multiply-adds, the vector carried through a loop."""
    acc = v4_of(0.0, 0.0, 0.0, 0.0)
    for m in range(lam.shape[0]):
        acc = v4_fma(lam[m], v4_load(b, 4 * m), acc)
    out = np.zeros(4)
    v4_store(out, 0, acc)
    return out


@njit(error_model="numpy", cache=False)
def _scalar_accumulate(b, lam):
    out = np.zeros(4)
    for i in range(4):
        acc = 0.0
        for m in range(lam.shape[0]):
            acc = fma(lam[m], b[4 * m + i], acc)
        out[i] = acc
    return out


def test_each_operation_gives_the_bits_of_the_scalar_code(rng):
    for _ in range(20):
        b = rng.normal(size=10) * 10.0 ** rng.integers(-5, 5, size=10)
        lam, s = rng.normal(size=2)
        assert np.array_equal(_lanes(b, lam, s), _scalar_lanes(b, lam, s))


def test_store_touches_only_its_four_lanes():
    out = _lanes(np.arange(10.0), 2.0, 3.0)
    assert np.all(out[16] == 0.0) and np.all(out[21:] == 0.0)
    assert out[17:21].tolist() == [0.0, 1.0, 2.0, 3.0]
    assert out[:4].tolist() == [2.0 * k + (k + 4) for k in range(1, 5)]  # λ b[1:5] + b[5:9]


def test_loop_carried_vector_equals_scalar_fused_sums(rng):
    b = rng.normal(size=32)
    lam = rng.normal(size=8)
    assert np.array_equal(_accumulate(b, lam), _scalar_accumulate(b, lam))
    ref = (lam[:, None] * b.reshape(8, 4)).sum(axis=0)
    assert np.allclose(_accumulate(b, lam), ref, rtol=1e-13, atol=1e-15)


def test_pure_python_fallback_agrees():
    code = (
        "import numpy as np; from ahrskit._simd import v4_fma, v4_load, v4_of, v4_store; "
        "b = np.arange(8.0); out = np.zeros(6); "
        "v4_store(out, 1, v4_fma(0.5, v4_load(b, 2), v4_of(1.0, 2.0, 3.0, 4.0))); "
        "print(out.tolist())"
    )
    env = {**os.environ, "AHRSKIT_DISABLE_JIT": "1"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True).stdout
    assert eval(out) == [0.0, 2.0, 3.5, 5.0, 6.5, 0.0]


def test_typers_reject_what_they_cannot_handle():
    """A 2-D array, a float offset or a tuple for a vector: a typing error at compile time."""
    import pytest

    from ahrskit._jit import JIT_DISABLED

    if JIT_DISABLED:
        pytest.skip("AHRSKIT_DISABLE_JIT is set")
    from numba.core.errors import TypingError

    @njit(cache=False)
    def load_2d(b):
        return v4_load(b, 0)

    @njit(cache=False)
    def load_at_float(b):
        return v4_load(b, 1.5)

    @njit(cache=False)
    def add_tuples(u):
        return v4_add(u, u)

    for kernel, arg in ((load_2d, np.zeros((2, 4))), (load_at_float, np.zeros(8)),
                        (add_tuples, (1.0, 2.0, 3.0, 4.0))):
        with pytest.raises(TypingError):
            kernel(arg)
