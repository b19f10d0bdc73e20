"""Translation of X given its rotation: Shiu & Ahmad 1989's stacked least squares.

From ``A X = X B`` the translation rows read ``(R_A - I) t_X = R_X t_B - t_A`` for every
motion (Shiu & Ahmad 1989, eq. (8); recalled in Zhuang & Roth 1991).  Stacking two or more
motions with non-parallel rotation axes gives a full-rank system; it is solved after the
rotation is final, so an orthonormalized rotation never leaves a bias in the translation.

Symmetric in the direction of a motion.  The reversed motion ``(A^-1, B^-1)`` gives the rows
``(R_A^T - I) t_X = -R_X R_B^T t_B + R_A^T t_A``, which equal the forward rows (times ``-R_A``)
only when the rotations fit exactly.  Both directions are stacked, so that the estimate does not
depend on which station of a pair comes first (re-listing the stations reverses motions); the
normal matrix is the same for both directions, ``2 I - R_A - R_A^T``.
"""

from __future__ import annotations

import numpy as np


def solve_translation(A: np.ndarray, B: np.ndarray, R_X: np.ndarray, weights=None) -> np.ndarray:
    """Least-squares ``t_X`` ``(..., 3)`` of ``(R_A - I) t_X = R_X t_B - t_A``.

    Parameters
    ----------
    A, B : ndarray, shape (..., M, 4, 4)
        Motion pairs.
    R_X : ndarray, shape (..., 3, 3)
        The (final) rotation of X.
    weights : ndarray, shape (..., M), optional
        Per-motion weights of the stacked rows.
    """
    RA, tA = A[..., :3, :3], A[..., :3, 3]
    RXt = np.swapaxes(R_X, -1, -2)
    d = B[..., :3, 3] @ RXt                                          # R_X t_B
    d -= tA
    # reversed motion: (R_A^T - I) t = R_X t_{B^-1} - t_{A^-1}, t_{B^-1} = -R_B^T t_B, t_{A^-1} = -R_A^T t_A
    dr = np.einsum("...mji,...mj->...mi", RA, tA)
    dr -= np.einsum("...mkj,...mk->...mj", B[..., :3, :3], B[..., :3, 3]) @ RXt
    if weights is not None:
        w = np.asarray(weights, float)
        d *= w[..., None]
        dr *= w[..., None]
        S, wsum = np.einsum("...m,...mij->...ij", w, RA), w.sum(-1)
    else:
        S, wsum = RA.sum(-3), RA.shape[-3]
    # sum_m (R_A - I)^T (R_A - I) = sum_m (2 I - R_A - R_A^T) (orthogonal R_A), and the right-hand
    # side sum_m (R_A - I)^T d + (R_A - I) dr, each summed in one pass without per-motion products
    N = 2.0 * np.asarray(wsum, float)[..., None, None] * np.eye(3) - S - np.swapaxes(S, -1, -2)
    b = (np.einsum("...mji,...mj->...i", RA, d) + np.einsum("...mij,...mj->...i", RA, dr)
         - d.sum(-2) - dr.sum(-2))
    return np.linalg.solve(2.0 * N, b[..., None])[..., 0]


def translation_residuals(A: np.ndarray, B: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Per-motion residual ``(R_A - I) t_X - R_X t_B + t_A`` ``(..., M, 3)``."""
    R_X, t_X = X[..., :3, :3], X[..., :3, 3]
    return (
        np.einsum("...mij,...j->...mi", A[..., :3, :3] - np.eye(3), t_X)
        - np.einsum("...ij,...mj->...mi", R_X, B[..., :3, 3])
        + A[..., :3, 3]
    )
