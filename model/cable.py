"""The cable: a prestressed string of linear finite elements with fixed ends.

The string lies along e1 from ``x_P1 + L_S1`` (the end where the cabins enter;
they travel towards -e1) to ``x_P8 - L_S2``; every roller contact point is a
node. Its transverse displacement ``w`` is along e2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from model.parameters import ModelParameters

__all__ = ["CableMesh", "cable_mesh", "segment_counts"]


def segment_counts(lengths: np.ndarray, ne: int) -> np.ndarray:
    """Elements per segment: about ``ne`` equal sizes, at least one per segment.

    Start from ``round(L / h)`` with ``h = sum(L) / ne`` and add (remove) an
    element where it shrinks (grows) the largest (smallest) element size the
    most (least). For the default geometry and ``ne = 20`` this gives the
    natural mesh 1 | 2 x 7 | 5 (every side element 0.177).
    """
    lengths = np.asarray(lengths, dtype=float)
    if ne < len(lengths):
        raise ValueError(f"ne = {ne} is fewer than the {len(lengths)} cable segments")
    h = lengths.sum() / ne
    n = np.maximum(1, np.rint(lengths / h).astype(int))
    while n.sum() < ne:
        k = int(np.argmax(lengths / n))
        n[k] += 1
    while n.sum() > ne:
        cand = np.where(n > 1, lengths / np.maximum(n - 1, 1), np.inf)
        k = int(np.argmin(cand))
        n[k] -= 1
    return n


@dataclass(frozen=True)
class CableMesh:
    """Node coordinates and element matrices of the string.

    Attributes
    ----------
    x : ndarray, shape (ne + 1,)
        Node coordinates along e1, decreasing (node 0 is the entry support).
    lengths : ndarray, shape (ne,)
        Element lengths.
    roller_nodes : ndarray of int, shape (8,)
        Node index of P1..P8.
    stiffness, mass : ndarray, shape (ne - 1, ne - 1)
        Matrices on the free nodes 1..ne-1 (the DOFs p_2..p_ne): ``N0 / l``
        string stiffness and consistent mass ``rhoA l / 6 [[2, 1], [1, 2]]``
        (``lumped`` gives ``rhoA l / 2`` per node instead).
    """

    x: np.ndarray
    lengths: np.ndarray
    roller_nodes: np.ndarray
    stiffness: np.ndarray
    mass: np.ndarray

    @property
    def ne(self) -> int:
        return len(self.lengths)

    def element_at(self, s: float) -> int:
        """Element containing coordinate ``s`` (clipped to the span)."""
        k = int(np.searchsorted(-self.x, -s, side="right")) - 1
        return min(max(k, 0), self.ne - 1)

    def shape_row(self, s: float) -> tuple[np.ndarray, np.ndarray]:
        """Interpolation ``w(s) = row @ X_free`` and its slope ``dw/ds = slope @ X_free``.

        Returns two arrays of shape (ne - 1,) on the free nodes.
        """
        e = self.element_at(s)
        l = self.lengths[e]
        xi = (self.x[e] - s) / l  # 0 at node e, 1 at node e+1
        row = np.zeros(self.ne + 1)
        slope = np.zeros(self.ne + 1)
        row[e], row[e + 1] = 1.0 - xi, xi
        slope[e], slope[e + 1] = 1.0 / l, -1.0 / l   # s decreases from node e to e+1
        return row[1:-1], slope[1:-1]

    def shape_rows(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised :meth:`shape_row`: two arrays of shape (len(s), ne - 1)."""
        s = np.asarray(s, dtype=float)
        e = np.clip(np.searchsorted(-self.x, -s, side="right") - 1, 0, self.ne - 1)
        l = self.lengths[e]
        xi = (self.x[e] - s) / l
        n = len(s)
        row = np.zeros((n, self.ne + 1))
        slope = np.zeros((n, self.ne + 1))
        k = np.arange(n)
        row[k, e], row[k, e + 1] = 1.0 - xi, xi
        slope[k, e], slope[k, e + 1] = 1.0 / l, -1.0 / l
        return row[:, 1:-1], slope[:, 1:-1]


def cable_mesh(params: ModelParameters, lumped_mass: bool = False) -> CableMesh:
    """Mesh the span with ``params.ne`` elements, rollers at nodes, fixed ends."""
    p = params
    xP = p.d_A + p.d_B + p.d_C - np.array(
        [0.0, 2 * p.d_A, 2 * p.d_B, 2 * (p.d_A + p.d_B),
         2 * p.d_C, 2 * (p.d_C + p.d_A), 2 * (p.d_C + p.d_B), 2 * (p.d_A + p.d_B + p.d_C)]
    )
    breaks = np.concatenate([[xP[0] + p.L_S1], xP, [xP[-1] - p.L_S2]])
    seg = -np.diff(breaks)
    counts = segment_counts(seg, p.ne)
    nodes = [breaks[0]]
    roller_nodes = []
    for k, (L, n) in enumerate(zip(seg, counts)):
        nodes.extend(breaks[k] - L * np.arange(1, n + 1) / n)
        if k < 8:
            roller_nodes.append(len(nodes) - 1)
    x = np.array(nodes)
    x[-1] = breaks[-1]
    lengths = -np.diff(x)
    ne = len(lengths)
    K = np.zeros((ne + 1, ne + 1))
    M = np.zeros((ne + 1, ne + 1))
    for e, l in enumerate(lengths):
        sl = slice(e, e + 2)
        K[sl, sl] += p.N0 / l * np.array([[1.0, -1.0], [-1.0, 1.0]])
        if lumped_mass:
            M[sl, sl] += p.rhoA_c * l / 2.0 * np.eye(2)
        else:
            M[sl, sl] += p.rhoA_c * l / 6.0 * np.array([[2.0, 1.0], [1.0, 2.0]])
    return CableMesh(
        x=x, lengths=lengths, roller_nodes=np.array(roller_nodes),
        stiffness=K[1:-1, 1:-1], mass=M[1:-1, 1:-1],
    )
