"""numba, when it is there: ``AVAILABLE`` says whether the compiled kernels exist. ``QUADSIM_NO_NUMBA=1`` in the
environment turns them off; the numpy path is the reference either way.

The kernels compile with numba's ``error_model="numpy"`` (a division by zero gives inf or NaN, as in numpy,
instead of raising): without a check on every division the particle loops vectorise, with the same operations
in the same order, so the same numbers. None of them uses fast-math but ``weighted_moments``.
"""

from __future__ import annotations

import os


def _user_cache_dir() -> str:
    """Where numba keeps the compiled kernels: the user's cache directory (``$XDG_CACHE_HOME`` or ``~/.cache``),
    never the checkout, unless ``NUMBA_CACHE_DIR`` says otherwise."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "quadsim", "numba")


try:  # optional: a compiled path; the numpy path is the reference
    if os.environ.get("QUADSIM_NO_NUMBA"):
        raise ImportError("QUADSIM_NO_NUMBA is set")
    os.environ.setdefault("NUMBA_CACHE_DIR", _user_cache_dir())
    import numba

    if not numba.config.CACHE_DIR:  # numba was imported ahead of this module, without NUMBA_CACHE_DIR
        numba.config.CACHE_DIR = _user_cache_dir()
    from numba.np.random import (
        _constants as ziggurat_tables,  # numpy's ziggurat tables, as numba ships them
    )
except ImportError:
    numba = ziggurat_tables = None

AVAILABLE = numba is not None


def jitable(function):
    """``function`` itself, callable from compiled code too when numba is there: arithmetic written once, run as
    Python where it is called from Python and compiled inside a kernel (numba's ``register_jitable``)."""
    if numba is None:
        return function
    from numba.extending import register_jitable

    return register_jitable(function)
