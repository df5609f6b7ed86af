"""Shaping filters driven by white noise, discretised exactly: the one copy of this math for the wind filters'
gust states and the truth's gust generator (``quadsim.wind.shaping``).

A linear system ``x' = A x + noise``, the noise white with intensity ``Qc`` (``E[n(t) n(t + tau)^T] = Qc
delta(tau)``):

* ``van_loan``: its exact discretisation over a step (Van Loan 1978), ``Phi = expm(A dt)`` and the covariance
  ``Qd = integral_0^dt expm(A s) Qc expm(A s)^T ds`` of the noise it gathers over the step;
* ``stationary_covariance``: its stationary covariance, the solution of ``A P + P A^T + Qc = 0`` (Lyapunov);
* ``gust_system``: the wind filters' gust states (``WindParams.gust_model``), a Gauss-Markov process per axis
  or the MIL-F-8785C Dryden filters, scaled to the stationary std sigma.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import linalg

from .params import WindParams


def van_loan(A: np.ndarray, Qc: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation ``(expm(A dt), integral_0^dt expm(A s) Qc expm(A s)^T ds)`` (Van Loan 1978):
    ``M = [[-A, Qc], [0, A^T]] dt``, ``E = expm(M)``, ``Phi = E22^T``, ``Qd = Phi E12``, made exactly
    symmetric."""
    n = len(A)
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n], M[:n, n:], M[n:, n:] = -A, Qc, A.T
    E = linalg.expm(M * dt_s)
    Phi = E[n:, n:].T
    Qd = Phi @ E[:n, n:]
    return Phi, 0.5 * (Qd + Qd.T)


def stationary_covariance(A: np.ndarray, Qc: np.ndarray) -> np.ndarray:
    """P with ``A P + P A^T + Qc = 0``, made exactly symmetric: the stationary covariance of a stable system."""
    P = linalg.solve_continuous_lyapunov(A, -Qc)
    return 0.5 * (P + P.T)


def gust_system(p: WindParams) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """``(A_g, Qc_g, names)``: the gust states' continuous dynamics ``x_g' = A_g x_g + noise`` with noise intensity
    ``Qc_g``, scaled so that the stationary std of u_g and w_g is sigma_u and sigma_w."""
    if p.gust_model == "none":
        return np.zeros((0, 0)), np.zeros((0, 0)), ()
    tau_u, tau_w = p.tau_s
    blocks = [(np.array([[-1.0 / tau_u]]), np.array([1.0]), p.sigma_u_mps)]
    if p.gust_model == "gauss_markov":
        blocks.append((np.array([[-1.0 / tau_w]]), np.array([1.0]), p.sigma_w_mps))
        names = ("u_g", "w_g")
    else:  # Dryden w: (1 + sqrt(3) T s) / (1 + T s)^2 = (b1 s + b0) / (s^2 + a1 s + a0), observable canonical form
        t = tau_w
        b1, b0, a1, a0 = math.sqrt(3.0) / t, 1.0 / t**2, 2.0 / t, 1.0 / t**2
        blocks.append((np.array([[-a1, 1.0], [-a0, 0.0]]), np.array([b1, b0]), p.sigma_w_mps))
        names = ("u_g", "w_g", "w_g_aux")
    A = linalg.block_diag(*(a for a, _, _ in blocks))
    Qc = np.zeros_like(A)
    i = 0
    for a, b, sigma in blocks:
        k = len(b)
        unit = stationary_covariance(a, np.outer(b, b))  # stationary covariance for unit intensity
        Qc[i:i + k, i:i + k] = np.outer(b, b) * sigma**2 / unit[0, 0]  # its first state (the gust) has std sigma
        i += k
    return A, Qc, names
