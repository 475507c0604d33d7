"""Eigenvalues of a square matrix through its block-triangular form.

The lumped models of cooperative systems on graphs without cycles (directed paths, trees) are
block triangular up to a permutation of their states: an agent's states drive its followers' and
never the other way. The eigenvalues of such a matrix are those of its diagonal blocks, the
strongly connected components of its sparsity graph (an exact zero is an absent edge), and the
blocks of identical agents are the same numbers. :func:`block_eigvals` computes each distinct
block's eigenvalues once: a directed path of 50 agents (1100 states, 50 blocks of two distinct
kinds) costs two small eigendecompositions instead of one of 1100 states. A matrix that is one
component (a directed cycle) is decomposed as a whole, as before.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

__all__ = ["triangular_blocks", "block_eigvals", "BLOCK_MIN_STATES"]

#: below this size the matrix is decomposed whole (finding its components costs more than it saves)
BLOCK_MIN_STATES = 64


def triangular_blocks(A) -> list[np.ndarray]:
    """The state index sets of the strongly connected components of ``A``'s sparsity graph (an edge
    ``j -> i`` wherever ``A[i, j] != 0``): ordered by them, ``A`` is block triangular. One set of
    all indices when ``A`` is irreducible."""
    A = np.asarray(A)
    n = A.shape[0]
    if n == 0:
        return []
    count, labels = connected_components(sp.csr_matrix(A != 0), directed=True, connection="strong")
    if count == 1:
        return [np.arange(n)]
    order = np.argsort(labels, kind="stable")
    splits = np.flatnonzero(np.diff(labels[order])) + 1
    return np.split(order, splits)


def block_eigvals(A, min_states: int = BLOCK_MIN_STATES) -> np.ndarray:
    """The eigenvalues of the square matrix ``A`` (with multiplicity, in no particular order), as
    the union of those of its diagonal blocks (:func:`triangular_blocks`); blocks with the same
    entries are decomposed once. Matrices below ``min_states`` are decomposed whole.

    Examples
    --------
    >>> A = np.array([[-1.0, 0.0, 0.0], [2.0, -1.0, 0.0], [0.0, 3.0, -2.0]])
    >>> sorted(block_eigvals(A, min_states=0).real.tolist())
    [-2.0, -1.0, -1.0]
    """
    A = np.asarray(A, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"block_eigvals: A must be square, got shape {A.shape}")
    n = A.shape[0]
    if n < max(int(min_states), 1):
        return np.linalg.eigvals(A) if n else np.zeros(0, complex)
    blocks = triangular_blocks(A)
    if len(blocks) == 1:
        return np.linalg.eigvals(A)
    seen, out = {}, []
    for idx in blocks:
        Ab = A[np.ix_(idx, idx)]
        key = (Ab.shape[0], Ab.tobytes())
        if key not in seen:
            seen[key] = np.linalg.eigvals(Ab).astype(complex)
        out.append(seen[key])
    return np.concatenate(out)
