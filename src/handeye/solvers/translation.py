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
    RA = A[..., :3, :3]
    C = RA - np.eye(3)
    Ct = np.swapaxes(C, -1, -2)
    tB = B[..., :3, 3] @ np.swapaxes(R_X, -1, -2)                  # R_X t_B
    d = tB - A[..., :3, 3]
    # reversed motion: (R_A^T - I) t = R_X t_{B^-1} - t_{A^-1}, t_{B^-1} = -R_B^T t_B, t_{A^-1} = -R_A^T t_A
    RtB = np.einsum("...mkj,...mk->...mj", B[..., :3, :3], B[..., :3, 3])      # R_B^T t_B
    dr = np.einsum("...mji,...mj->...mi", RA, A[..., :3, 3]) - RtB @ np.swapaxes(R_X, -1, -2)
    N = Ct @ C                                                      # = C C^T = 2 I - R_A - R_A^T
    b = np.einsum("...mij,...mj->...mi", Ct, d) + np.einsum("...mij,...mj->...mi", C, dr)
    if weights is not None:
        w = np.asarray(weights, float)
        N = N * w[..., None, None]
        b = b * w[..., None]
    return np.linalg.solve(2.0 * N.sum(-3), b.sum(-2)[..., None])[..., 0]


def translation_residuals(A: np.ndarray, B: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Per-motion residual ``(R_A - I) t_X - R_X t_B + t_A`` ``(..., M, 3)``."""
    R_X, t_X = X[..., :3, :3], X[..., :3, 3]
    return (
        np.einsum("...mij,...j->...mi", A[..., :3, :3] - np.eye(3), t_X)
        - np.einsum("...ij,...mj->...mi", R_X, B[..., :3, 3])
        + A[..., :3, 3]
    )
