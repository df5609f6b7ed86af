"""Standard normals for the particle filters' process noise: numpy's own algorithm, compiled.

``fill_normals(state, out)`` draws from an SFC64 state (4 uint64 words, advanced in place) with SFC64's output
function and numpy's 256-layer ziggurat with numpy's tables (as numba ships them). The numbers equal
``np.random.Generator(np.random.SFC64(...)).standard_normal`` bit for bit, and the generator's state after the
draw is the same; the process-noise stream of a particle filter is an SFC64 generator for this reason
(``noise_stream``).
"""

from __future__ import annotations

import math

import numpy as np

from .compiler import AVAILABLE, numba
from .compiler import ziggurat_tables as _zig


def noise_stream(rng: np.random.Generator) -> np.random.Generator:
    """The process-noise stream of a particle filter built from ``rng``: an SFC64 generator seeded from four
    64-bit draws of ``rng`` (which advance it), so that the compiled kernel can draw it (``fill_normals``)."""
    words = rng.bit_generator.random_raw(4)
    return np.random.Generator(np.random.SFC64(np.random.SeedSequence([int(v) for v in words])))


def live_state(generator: np.random.Generator) -> np.ndarray | None:
    """A uint64 view (4,) of the SFC64 state words inside ``generator``'s bit generator (numpy's C struct,
    through ``bit_generator.ctypes.state_address``), so that ``fill_normals`` advances the generator itself
    without a round trip through its ``state`` dict; None when numba is absent, the generator is not SFC64, or
    the view does not read the state the generator reports."""
    if not AVAILABLE or generator.bit_generator.state["bit_generator"] != "SFC64":
        return None
    import ctypes

    address = generator.bit_generator.ctypes.state_address
    words = np.ctypeslib.as_array(ctypes.cast(address, ctypes.POINTER(ctypes.c_uint64)), shape=(4,))
    if words.tolist() != [int(v) for v in generator.bit_generator.state["state"]["state"]]:
        return None
    return words


def normals(generator: np.random.Generator, out: np.ndarray, words: np.ndarray | None = None) -> np.ndarray:
    """``generator.standard_normal(out=out)``: the compiled ziggurat on ``words = live_state(generator)`` when
    given (and still the generator's own memory: a copied filter's words are not), numpy's otherwise; the same
    numbers and the same state afterwards either way."""
    if (words is not None and out.flags.c_contiguous
            and words.ctypes.data == generator.bit_generator.ctypes.state_address):
        fill_normals(words, out.reshape(-1))
        return out
    return generator.standard_normal(out=out)


if AVAILABLE:
    _KI = np.asarray(_zig.ki_double, dtype=np.uint64)
    _WI = np.asarray(_zig.wi_double, dtype=np.float64)
    _FI = np.asarray(_zig.fi_double, dtype=np.float64)
    _R = float(_zig.ziggurat_nor_r)
    _INV_R = float(_zig.ziggurat_nor_inv_r)

    @numba.njit(cache=True, inline="always")
    def _sfc64(a, b, c, w):
        """numpy's sfc64_next on the state (a, b, c, counter) held in locals: (new state..., output)."""
        tmp = a + b + w
        return b ^ (b >> np.uint64(11)), c + (c << np.uint64(3)), ((c << np.uint64(24)) | (c >> np.uint64(40))) + tmp, \
            w + np.uint64(1), tmp

    @numba.njit(cache=True, error_model="numpy")
    def fill_normals(s, out):
        """numpy's ``random_standard_normal`` (ziggurat, 256 layers) into ``out`` (1-D) from the SFC64 state
        s (4 uint64, advanced in place). The state lives in locals during the loop (the compiler cannot keep it
        in registers through the array); doubles are numpy's ``(next64 >> 11) / 2^53``."""
        ki, wi, fi = _KI, _WI, _FI
        a, b, c, w = s[0], s[1], s[2], s[3]
        for j in range(out.size):
            while True:
                a, b, c, w, r = _sfc64(a, b, c, w)
                idx = r & np.uint64(0xFF)
                r >>= np.uint64(8)
                sign = r & np.uint64(1)
                rabs = (r >> np.uint64(1)) & np.uint64(0x000FFFFFFFFFFFFF)
                x = float(rabs) * wi[idx]
                if sign:
                    x = -x
                if rabs < ki[idx]:
                    break
                if idx == 0:  # the base strip's tail, beyond r: Marsaglia's exponential method
                    while True:
                        a, b, c, w, r1 = _sfc64(a, b, c, w)
                        a, b, c, w, r2 = _sfc64(a, b, c, w)
                        xx = -_INV_R * math.log1p(-(float(r1 >> np.uint64(11)) * (1.0 / 9007199254740992.0)))
                        yy = -math.log1p(-(float(r2 >> np.uint64(11)) * (1.0 / 9007199254740992.0)))
                        if yy + yy > xx * xx:
                            x = -(_R + xx) if (rabs >> np.uint64(8)) & np.uint64(1) else _R + xx
                            break
                    break
                a, b, c, w, r1 = _sfc64(a, b, c, w)
                if (fi[idx - 1] - fi[idx]) * (float(r1 >> np.uint64(11)) * (1.0 / 9007199254740992.0)) + fi[idx] \
                        < math.exp(-0.5 * x * x):
                    break
            out[j] = x
        s[0], s[1], s[2], s[3] = a, b, c, w
else:
    fill_normals = None
