"""Galerkin basis of the hoisting beam: cantilever eigenfunctions with a tip mass.

Nondimensional Euler-Bernoulli cantilever (``rhoA = EI = L = 1``) clamped at
x = 0 with a point mass ``mu`` at x = 1. The eigenvalues ``b`` solve
``1 + cos b cosh b + mu b (cos b sinh b - sin b cosh b) = 0`` and the
eigenfunctions are ``cosh bx - cos bx - s (sinh bx - sin bx)`` with
``s = (cosh b + cos b) / (sinh b + sin b)`` (zero moment at the tip).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.optimize import brentq

__all__ = ["cantilever_eigenvalues", "BeamBasis", "beam_basis"]


def _freq_eq(b: np.ndarray | float, mu: float) -> np.ndarray | float:
    # divided by cosh(b) to keep it O(1) for large b
    return (1.0 / np.cosh(b) + np.cos(b) + mu * b * (np.cos(b) * np.tanh(b) - np.sin(b)))


def cantilever_eigenvalues(n: int, mu: float) -> np.ndarray:
    """First ``n`` roots ``b_k`` of the tip-mass cantilever frequency equation.

    Parameters
    ----------
    n : int
        Number of roots.
    mu : float
        Tip mass over beam mass (>= 0).

    Returns
    -------
    ndarray, shape (n,)
        ``b_k``; the nondimensional circular frequencies are ``b_k**2``.
    """
    if mu < 0:
        raise ValueError(f"tip-mass ratio must be >= 0, got {mu}")
    roots: list[float] = []
    # roots are about pi apart (b_k -> (k - 1/2) pi); a 0.01 grid brackets each one
    grid = np.arange(1e-6, np.pi * (n + 1) + 2.0, 0.01)
    vals = np.asarray(_freq_eq(grid, mu))
    for k in np.nonzero(np.sign(vals[:-1]) * np.sign(vals[1:]) < 0)[0]:
        roots.append(brentq(_freq_eq, grid[k], grid[k + 1], args=(mu,), xtol=1e-14))
        if len(roots) == n:
            break
    return np.array(roots)


@dataclass(frozen=True)
class BeamBasis:
    """``n`` trial functions, their Gram matrices and tip values.

    Attributes
    ----------
    b : ndarray, shape (n,)
        Eigenvalues of the frequency equation.
    mass : ndarray, shape (n, n)
        ``int_0^1 Phi_k Phi_l dx`` (beam mass only, the tip mass is added by the model).
    stiffness : ndarray, shape (n, n)
        ``int_0^1 Phi_k'' Phi_l'' dx``.
    tip : ndarray, shape (n,)
        ``Phi_k(1)`` (functions scaled to ``max |Phi_k| = 1``, ``Phi_k(1) > 0``).
    """

    b: np.ndarray
    mass: np.ndarray
    stiffness: np.ndarray
    tip: np.ndarray
    scale: np.ndarray

    def shapes(self, x: np.ndarray) -> np.ndarray:
        """``Phi_k(x)``, shape (n, len(x))."""
        return _phi(self.b, np.asarray(x, dtype=float), 0) * self.scale[:, None]


def _phi(b: np.ndarray, x: np.ndarray, deriv: int) -> np.ndarray:
    s = (np.cosh(b) + np.cos(b)) / (np.sinh(b) + np.sin(b))
    bx = np.outer(b, x)
    bb = b[:, None] ** deriv
    if deriv == 0:
        f = np.cosh(bx) - np.cos(bx) - s[:, None] * (np.sinh(bx) - np.sin(bx))
    elif deriv == 2:
        f = np.cosh(bx) + np.cos(bx) - s[:, None] * (np.sinh(bx) + np.sin(bx))
    else:
        raise ValueError(deriv)
    return bb * f


@lru_cache(maxsize=1)
def _gauss(n: int) -> tuple[np.ndarray, np.ndarray]:
    return np.polynomial.legendre.leggauss(n)


@lru_cache(maxsize=32)
def beam_basis(n: int, mu: float) -> BeamBasis:
    """Build the ``n``-function Galerkin basis for tip-mass ratio ``mu`` (cached)."""
    b = cantilever_eigenvalues(n, mu)
    x, w = _gauss(200)
    x = 0.5 * (x + 1.0)
    w = 0.5 * w
    phi = _phi(b, x, 0)
    grid = np.linspace(0.0, 1.0, 2001)
    raw = _phi(b, grid, 0)
    scale = 1.0 / np.max(np.abs(raw), axis=1)
    tip_raw = _phi(b, np.array([1.0]), 0)[:, 0]
    scale = scale * np.sign(tip_raw)
    phi = phi * scale[:, None]
    d2 = _phi(b, x, 2) * scale[:, None]
    mass = (phi * w) @ phi.T
    stiff = (d2 * w) @ d2.T
    tip = tip_raw * scale
    return BeamBasis(b=b, mass=mass, stiffness=stiff, tip=tip, scale=scale)
