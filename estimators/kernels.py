"""Compiled kernels (numba) for the particle filters' steps, and the plain-numpy reference they equal.

The bootstrap PF's predict is the quadrotor's RK4 step and the process noise, for every particle. In numpy both
are memory-bound chains of whole-array operations (~130 for the RK4 step), and numpy's ``standard_normal``
costs ~10 ns a number here. The kernels do the same arithmetic in one pass each. They compile with numba's
``error_model="numpy"`` (a division by zero gives inf or NaN, as in numpy, instead of raising): without the
check on every division the particle loops vectorise, ~3.7x faster for the RK4 step, with the same operations
in the same order, so the same numbers.

* ``fill_normals(state, out)``: standard normals from an SFC64 state (4 uint64 words, advanced in place),
  numpy's own algorithm: SFC64's output function and numpy's 256-layer ziggurat with numpy's tables (as numba
  ships them). The numbers equal ``np.random.Generator(np.random.SFC64(...)).standard_normal`` bit for bit,
  and the generator's state after the draw is the same; the process-noise stream of a particle filter is an
  SFC64 generator for this reason (``noise_stream``).
* ``weighted_moments(X, W, mean, cov)``: the weighted mean and covariance of a six-state cloud, one pass each per
  candidate. Its sums over the particles are reassociated (so that they run in SIMD lanes, ~6x faster than the
  numpy path's products), so they equal the numpy path's to rounding (~1e-15 of the spread), not bit for bit;
  they are outputs only, no particle or weight depends on them.
* ``systematic_gather(X, W, rows, u, out)``: systematic resampling and the gather of the resampled cloud in
  one pass, the arithmetic of ``estimators.resampling.systematic`` (the same particles, in the same order).
* ``rbpf_quadrotor_predict``: the Rao-Blackwellised filter's predict for the quadrotor, each particle's Kalman
  prediction with the RK4 step's linear part in closed form (``estimators.rbpf``'s numpy path finds it by
  differences of ``propagate``: the same to rounding).
* ``rbpf_linear_update``: the Rao-Blackwellised filter's update for a linear sensor, every particle's
  predictive likelihood and Kalman update in one pass (the numpy path's numbers to rounding).
* ``quadrotor_step(X, t1, te, noise, q_std, out, ...)``: ``estimators.model._rk4_step_rows`` (the same
  floating-point operations in the same order) plus ``noise * q_std``, particle by particle. The two
  tangents per particle come from numpy's vectorised ``tan`` (``t1 = tan(theta / 2)``, ``te = tan(e / 2)``),
  so the results equal the numpy path bit for bit.

Without numba (``AVAILABLE`` False) the particle filter runs the numpy path, which stays the tested
reference; ``QUADSIM_NO_NUMBA=1`` in the environment turns the kernels off.
"""

from __future__ import annotations

import math
import os

import numpy as np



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

    if not numba.config.CACHE_DIR:  # numba was imported before this module, without NUMBA_CACHE_DIR
        numba.config.CACHE_DIR = _user_cache_dir()
    from numba.np.random import _constants as _zig
except ImportError:
    numba = None

AVAILABLE = numba is not None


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

    @numba.njit(cache=True, error_model="numpy")
    def quadrotor_step(X, t1, te, noise, q_std, out, thrust, torque, h, g, mass, inertia, sc, cc):
        """One RK4 step of every particle X (6, P, N) into out (6, P, N), plus noise (6, N) * q_std (6, P);
        t1 = tan(theta / 2), te = tan(e / 2) (P, N); sc, cc = sin, cos of h^2 a / 4. The operations of
        ``estimators.model._rk4_step_rows``, in its order."""
        a = torque / inertia
        fm = thrust / mass
        h2 = 0.5 * h
        h6 = h / 6.0
        P, N = X.shape[1], X.shape[2]
        for p in range(P):
            s0, s1_, s2_, s3_, s4_, s5 = q_std[0, p], q_std[1, p], q_std[2, p], q_std[3, p], q_std[4, p], q_std[5, p]
            for i in range(N):
                pn, hh, vu, vw, q = X[0, p, i], X[1, p, i], X[2, p, i], X[3, p, i], X[5, p, i]
                q2 = q + h2 * a
                q4 = q + h * a
                t = t1[p, i]
                t2 = t * t
                inv = 1.0 / (1.0 + t2)
                s1 = (t + t) * inv
                c1 = (1.0 - t2) * inv
                t = te[p, i]
                t2 = t * t
                inv = 1.0 / (1.0 + t2)
                se = (t + t) * inv
                ce = (1.0 - t2) * inv
                s3 = s1 * ce + c1 * se
                c3 = c1 * ce - s1 * se
                s4 = s3 * ce + c3 * se
                c4 = c3 * ce - s3 * se
                s2 = s3 * cc - c3 * sc
                c2 = c3 * cc + s3 * sc
                nku1 = q * vw + s1 * g
                kw1 = (q * vu + c1 * g) - fm
                kp1 = vu * c1 + vw * s1
                kh1 = vu * s1 - vw * c1
                u_s = vu - nku1 * h2
                w_s = vw + kw1 * h2
                nku2 = q2 * w_s + s2 * g
                kw2 = (q2 * u_s + c2 * g) - fm
                kp2 = u_s * c2 + w_s * s2
                kh2 = u_s * s2 - w_s * c2
                u_s = vu - nku2 * h2
                w_s = vw + kw2 * h2
                nku3 = q2 * w_s + s3 * g
                kw3 = (q2 * u_s + c3 * g) - fm
                kp3 = u_s * c3 + w_s * s3
                kh3 = u_s * s3 - w_s * c3
                u_s = vu - nku3 * h
                w_s = vw + kw3 * h
                nku4 = q4 * w_s + s4 * g
                kw4 = (q4 * u_s + c4 * g) - fm
                kp4 = u_s * c4 + w_s * s4
                kh4 = u_s * s4 - w_s * c4
                out[0, p, i] = (pn + (((kp2 + kp3) * 2.0 + kp1) + kp4) * h6) + noise[0, i] * s0
                out[1, p, i] = (hh + (((kh2 + kh3) * 2.0 + kh1) + kh4) * h6) + noise[1, i] * s1_
                out[2, p, i] = (vu - (((nku2 + nku3) * 2.0 + nku1) + nku4) * h6) + noise[2, i] * s2_
                out[3, p, i] = (vw + (((kw2 + kw3) * 2.0 + kw1) + kw4) * h6) + noise[3, i] * s3_
                out[4, p, i] = (X[4, p, i] + ((q2 * 4.0 + q) + q4) * h6) + noise[4, i] * s4_
                out[5, p, i] = (q + h * a) + noise[5, i] * s5
    # reassociation lets the sums over particles run in SIMD lanes: the moments equal the numpy path's to
    # rounding, not bit for bit (they are outputs: no particle or weight depends on them)
    @numba.njit(cache=True, error_model="numpy", fastmath={"reassoc", "contract"})
    def weighted_moments(X, W, mean, cov):
        """Per candidate p of a six-state cloud X (6, P, N) with weights W (P, N): the mean
        mean[p] = sum_i W[p, i] X[:, p, i] (P, 6) and, when cov has candidates ((P, 6, 6); else (0, 6, 6)), the
        weighted covariance sum_i W[p, i] (X[:, p, i] - mean[p]) (...)^T, exactly symmetric. One pass for the
        mean, one for the 21 products (six rows written out: one loop with 21 accumulators, which vectorises)."""
        N = X.shape[2]
        for p in range(X.shape[1]):
            w = W[p]
            r0, r1, r2, r3, r4, r5 = X[0, p], X[1, p], X[2, p], X[3, p], X[4, p], X[5, p]
            m0 = m1 = m2 = m3 = m4 = m5 = 0.0
            for i in range(N):
                wi = w[i]
                m0 += wi * r0[i]
                m1 += wi * r1[i]
                m2 += wi * r2[i]
                m3 += wi * r3[i]
                m4 += wi * r4[i]
                m5 += wi * r5[i]
            mean[p, 0], mean[p, 1], mean[p, 2], mean[p, 3], mean[p, 4], mean[p, 5] = m0, m1, m2, m3, m4, m5
            if cov.shape[0] == 0:
                continue
            c00 = c10 = c11 = c20 = c21 = c22 = c30 = c31 = c32 = c33 = 0.0
            c40 = c41 = c42 = c43 = c44 = c50 = c51 = c52 = c53 = c54 = c55 = 0.0
            for i in range(N):
                wi = w[i]
                d0, d1, d2, d3, d4, d5 = r0[i] - m0, r1[i] - m1, r2[i] - m2, r3[i] - m3, r4[i] - m4, r5[i] - m5
                e0, e1, e2, e3, e4, e5 = wi * d0, wi * d1, wi * d2, wi * d3, wi * d4, wi * d5
                c00 += e0 * d0
                c10 += e1 * d0
                c11 += e1 * d1
                c20 += e2 * d0
                c21 += e2 * d1
                c22 += e2 * d2
                c30 += e3 * d0
                c31 += e3 * d1
                c32 += e3 * d2
                c33 += e3 * d3
                c40 += e4 * d0
                c41 += e4 * d1
                c42 += e4 * d2
                c43 += e4 * d3
                c44 += e4 * d4
                c50 += e5 * d0
                c51 += e5 * d1
                c52 += e5 * d2
                c53 += e5 * d3
                c54 += e5 * d4
                c55 += e5 * d5
            lower = np.array((c00, c10, c11, c20, c21, c22, c30, c31, c32, c33, c40, c41, c42, c43, c44,
                              c50, c51, c52, c53, c54, c55))  # row by row
            C = cov[p]
            at = 0
            for j in range(6):
                for k in range(j + 1):
                    C[j, k] = C[k, j] = lower[at]
                    at += 1
    @numba.njit(cache=True, error_model="numpy")
    def systematic_gather(X, W, rows, u, out):
        """Systematic resampling of the candidates ``rows`` of the cloud X (n, P, N) by their weights W (P, N),
        candidate rows[j] with the uniform u[j], gathered into out[:, j] (n, k, N). ``estimators.resampling``'s
        arithmetic (cumulative weights normalised by their total, the last set to 1; ceil(N C - u) positions
        below each, clipped to [0, N]), so the same particles are copied, in the same order."""
        n, N = X.shape[0], X.shape[2]
        c = np.empty(N)
        src = np.empty(N, dtype=np.int64)
        for j in range(rows.size):
            p = rows[j]
            acc = 0.0
            for i in range(N):
                acc += W[p, i]
                c[i] = acc
            total = c[N - 1]
            prev = 0
            for i in range(N):
                ci = 1.0 if i == N - 1 else c[i] / total
                stop = int(min(max(math.ceil(ci * N - u[j]), 0.0), float(N)))
                for pos in range(prev, stop):
                    src[pos] = i
                prev = stop
            for s in range(n):  # one state row at a time: contiguous writes
                for pos in range(N):
                    out[s, j, pos] = X[s, p, src[pos]]
    @numba.njit(cache=True, error_model="numpy")
    def rbpf_quadrotor_predict(X, t1, te, xi_noise, q_lin, out, thrust, torque, h, g, mass, inertia, sc, cc):
        """The Rao-Blackwellised PF's predict for the quadrotor (``estimators.rbpf``), cloud rows
        [theta, q, p_n, h, u, w, Sigma (16, row-major over p_n, h, u, w)] (22, P, N) into out: each particle's
        Kalman mean by the RK4 step (``quadrotor_step``'s operations), its covariance Phi Sigma Phi^T + Q_LL
        with Phi the RK4 step's exact linear part, and the pitch pair's RK4 step plus ``xi_noise`` (2, P, N).

        Phi in closed form: the linear states' derivative is A_s x_L + b_s at stage s, A_s zero but for the
        velocity columns, B_s = [[c, s], [s, -c]] (positions) and C_s = [[0, -q], [q, 0]] (velocities) at the
        stage's pitch; RK4's stage Jacobians are then K_s = A_s X_s with velocity blocks V_1 = I,
        V_2 = I + h/2 C_1 V_1, V_3 = I + h/2 C_2 V_2, V_4 = I + h C_3 V_3, and
        Phi = [[I, h/6 sum_s w_s B_s V_s], [0, I + h/6 sum_s w_s C_s V_s]], w = (1, 2, 2, 1)."""
        a = torque / inertia
        fm = thrust / mass
        h2 = 0.5 * h
        h6 = h / 6.0
        P, N = X.shape[1], X.shape[2]
        S = np.empty((4, 4))
        F = np.zeros((4, 4))
        T = np.empty((4, 4))
        for p in range(P):
            for i in range(N):
                th, q, pn, hh, vu, vw = X[0, p, i], X[1, p, i], X[2, p, i], X[3, p, i], X[4, p, i], X[5, p, i]
                q2 = q + h2 * a
                q4 = q + h * a
                t = t1[p, i]
                t2 = t * t
                inv = 1.0 / (1.0 + t2)
                s1 = (t + t) * inv
                c1 = (1.0 - t2) * inv
                t = te[p, i]
                t2 = t * t
                inv = 1.0 / (1.0 + t2)
                se = (t + t) * inv
                ce = (1.0 - t2) * inv
                s3 = s1 * ce + c1 * se
                c3 = c1 * ce - s1 * se
                s4 = s3 * ce + c3 * se
                c4 = c3 * ce - s3 * se
                s2 = s3 * cc - c3 * sc
                c2 = c3 * cc + s3 * sc
                nku1 = q * vw + s1 * g
                kw1 = (q * vu + c1 * g) - fm
                kp1 = vu * c1 + vw * s1
                kh1 = vu * s1 - vw * c1
                u_s = vu - nku1 * h2
                w_s = vw + kw1 * h2
                nku2 = q2 * w_s + s2 * g
                kw2 = (q2 * u_s + c2 * g) - fm
                kp2 = u_s * c2 + w_s * s2
                kh2 = u_s * s2 - w_s * c2
                u_s = vu - nku2 * h2
                w_s = vw + kw2 * h2
                nku3 = q2 * w_s + s3 * g
                kw3 = (q2 * u_s + c3 * g) - fm
                kp3 = u_s * c3 + w_s * s3
                kh3 = u_s * s3 - w_s * c3
                u_s = vu - nku3 * h
                w_s = vw + kw3 * h
                nku4 = q4 * w_s + s4 * g
                kw4 = (q4 * u_s + c4 * g) - fm
                kp4 = u_s * c4 + w_s * s4
                kh4 = u_s * s4 - w_s * c4
                out[2, p, i] = pn + (((kp2 + kp3) * 2.0 + kp1) + kp4) * h6
                out[3, p, i] = hh + (((kh2 + kh3) * 2.0 + kh1) + kh4) * h6
                out[4, p, i] = vu - (((nku2 + nku3) * 2.0 + nku1) + nku4) * h6
                out[5, p, i] = vw + (((kw2 + kw3) * 2.0 + kw1) + kw4) * h6
                out[0, p, i] = (th + ((q2 * 4.0 + q) + q4) * h6) + xi_noise[0, p, i]
                out[1, p, i] = (q + h * a) + xi_noise[1, p, i]
                # Phi's blocks: accumulate sum_s w_s B_s V_s (Gp) and sum_s w_s C_s V_s (Gv) with V_s (2 x 2)
                v00, v01, v10, v11 = 1.0, 0.0, 0.0, 1.0
                gp00 = gp01 = gp10 = gp11 = 0.0
                gv00 = gv01 = gv10 = gv11 = 0.0
                for st in range(4):
                    if st == 0:
                        cs, ss, qs, wgt, step = c1, s1, q, 1.0, h2
                    elif st == 1:
                        cs, ss, qs, wgt, step = c2, s2, q2, 2.0, h2
                    elif st == 2:
                        cs, ss, qs, wgt, step = c3, s3, q2, 2.0, h
                    else:
                        cs, ss, qs, wgt, step = c4, s4, q4, 1.0, 0.0
                    # B V and C V
                    b00 = cs * v00 + ss * v10
                    b01 = cs * v01 + ss * v11
                    b10 = ss * v00 - cs * v10
                    b11 = ss * v01 - cs * v11
                    k00 = -qs * v10
                    k01 = -qs * v11
                    k10 = qs * v00
                    k11 = qs * v01
                    gp00 += wgt * b00
                    gp01 += wgt * b01
                    gp10 += wgt * b10
                    gp11 += wgt * b11
                    gv00 += wgt * k00
                    gv01 += wgt * k01
                    gv10 += wgt * k10
                    gv11 += wgt * k11
                    v00, v01, v10, v11 = 1.0 + step * k00, step * k01, step * k10, 1.0 + step * k11
                F[0, 0] = F[1, 1] = 1.0
                F[0, 2], F[0, 3], F[1, 2], F[1, 3] = h6 * gp00, h6 * gp01, h6 * gp10, h6 * gp11
                F[2, 2], F[2, 3], F[3, 2], F[3, 3] = 1.0 + h6 * gv00, h6 * gv01, h6 * gv10, 1.0 + h6 * gv11
                for r in range(4):
                    for c in range(4):
                        S[r, c] = X[6 + 4 * r + c, p, i]
                for r in range(4):  # T = Phi Sigma
                    for c in range(4):
                        acc = 0.0
                        for k in range(4):
                            acc += F[r, k] * S[k, c]
                        T[r, c] = acc
                for r in range(4):  # Phi Sigma Phi^T + Q, exactly symmetric
                    for c in range(r, 4):
                        acc1 = 0.0
                        acc2 = 0.0
                        for k in range(4):
                            acc1 += T[r, k] * F[c, k]
                            acc2 += T[c, k] * F[r, k]
                        v = 0.5 * (acc1 + acc2) + q_lin[r, c, p]
                        out[6 + 4 * r + c, p, i] = v
                        out[6 + 4 * c + r, p, i] = v
    @numba.njit(cache=True, error_model="numpy")
    def rbpf_linear_update(X, n_sampled, H_N, H_L, z, R, logdet_R, logw, mean_out, sigma_out, z_hat, S_out):
        """The Rao-Blackwellised PF's update for a linear sensor z = H_N xi + H_L x_L + v (``estimators.rbpf``),
        every particle of the cloud X (rows: the sampled states, the b linear means, Sigma's b^2 entries):
        the predicted reading z_hat (m, P, N) and its covariance S = H_L Sigma H_L^T + R (m, m, P, N), the
        log-likelihood log N(z; z_hat, S) up to the constant of R, logw (P, N) (-inf where S is not positive
        definite), and the Kalman posterior mean_out (b, P, N), sigma_out (b, b, P, N):
        m + A^T e and Sigma - A^T A with L L^T = S, e = L^-1 (z - z_hat), A = L^-1 (Sigma H_L^T)^T."""
        a = n_sampled
        m, b = H_L.shape
        P, N = X.shape[1], X.shape[2]
        Sg = np.empty((b, b))
        G = np.empty((b, m))
        S = np.empty((m, m))
        L = np.zeros((m, m))
        e = np.empty(m)
        A = np.empty((m, b))
        for p in range(P):
            for i in range(N):
                for r in range(b):
                    for c in range(b):
                        Sg[r, c] = X[a + b + b * r + c, p, i]
                for k in range(m):
                    acc = 0.0
                    for j in range(a):
                        acc += H_N[k, j] * X[j, p, i]
                    for j in range(b):
                        acc += H_L[k, j] * X[a + j, p, i]
                    z_hat[k, p, i] = acc
                for r in range(b):  # G = Sigma H_L^T
                    for k in range(m):
                        acc = 0.0
                        for j in range(b):
                            acc += Sg[r, j] * H_L[k, j]
                        G[r, k] = acc
                for k in range(m):  # S = H_L G + R, symmetric
                    for l in range(k, m):
                        acc1 = 0.0
                        acc2 = 0.0
                        for j in range(b):
                            acc1 += H_L[k, j] * G[j, l]
                            acc2 += H_L[l, j] * G[j, k]
                        v = 0.5 * (acc1 + acc2) + R[k, l, p]
                        S[k, l] = v
                        S[l, k] = v
                        S_out[k, l, p, i] = v
                        S_out[l, k, p, i] = v
                good = True
                logdet = 0.0
                for j in range(m):  # Cholesky
                    d = S[j, j]
                    for k in range(j):
                        d -= L[j, k] * L[j, k]
                    if not d > 0.0:
                        good = False
                        break
                    L[j, j] = math.sqrt(d)
                    logdet += 2.0 * math.log(L[j, j])
                    for r in range(j + 1, m):
                        v = S[r, j]
                        for k in range(j):
                            v -= L[r, k] * L[j, k]
                        L[r, j] = v / L[j, j]
                if not good:
                    logw[p, i] = -np.inf
                    for r in range(b):
                        mean_out[r, p, i] = X[a + r, p, i]
                        for c in range(b):
                            sigma_out[r, c, p, i] = Sg[r, c]
                    continue
                maha = 0.0
                for k in range(m):  # e = L^-1 (z - z_hat), A = L^-1 G^T
                    v = z[k] - z_hat[k, p, i]
                    for j in range(k):
                        v -= L[k, j] * e[j]
                    e[k] = v / L[k, k]
                    maha += e[k] * e[k]
                    for r in range(b):
                        v = G[r, k]
                        for j in range(k):
                            v -= L[k, j] * A[j, r]
                        A[k, r] = v / L[k, k]
                logw[p, i] = -0.5 * (maha + (logdet - logdet_R[p]))
                for r in range(b):
                    acc = X[a + r, p, i]
                    for k in range(m):
                        acc += A[k, r] * e[k]
                    mean_out[r, p, i] = acc
                    for c in range(r, b):
                        acc = 0.0
                        for k in range(m):
                            acc += A[k, r] * A[k, c]
                        v = Sg[r, c] - acc
                        sigma_out[r, c, p, i] = v
                        sigma_out[c, r, p, i] = v
else:
    fill_normals = quadrotor_step = weighted_moments = systematic_gather = None
    rbpf_quadrotor_predict = rbpf_linear_update = None


def half_angle_tangents(theta: np.ndarray, q: np.ndarray, torque: float, h: float, inertia: float, t1: np.ndarray,
                        te: np.ndarray):
    """``tan(theta / 2)`` and ``tan(e / 2)``, ``e = (q + h a / 2) h / 2``, of the particles' pitch and pitch rate
    (P, N) into t1, te (P, N): the operations of ``_rk4_step_rows`` (numpy's vectorised tan) for the kernels."""
    a = torque / inertia
    h2 = 0.5 * h
    np.multiply(theta, 0.5, out=t1)
    np.tan(t1, out=t1)
    np.add(q, h2 * a, out=te)
    np.multiply(te, h2, out=te)
    np.multiply(te, 0.5, out=te)
    np.tan(te, out=te)
