"""State balancing: a diagonal similarity by powers of two that equalizes a realization's scales.

``x = diag(d) x_b`` with ``d`` of powers of two (exact in floating point) gives
``A_b = D^-1 A D``, ``B_b = D^-1 B``, ``C_b = C D``: the same input-output map, with the row norms
of ``[A B]`` and the column norms of ``[A; C]`` equalized. LMIs written on the balanced
realization are far better scaled (the H-inf elimination on the F-16 weighted plant: step 1's
LMI optimum 0.1188 in raw coordinates, with the interior-point solver stopping early, against
0.0865 balanced and the two-Riccati optimum 0.0854), and a state similarity changes nothing an
input-output certificate states.
"""

from __future__ import annotations

import numpy as np

from drake_coop.linear.statespace import StateSpace

__all__ = ["balance_states", "balanced"]


def balance_states(systems, iterations: int = 30) -> np.ndarray:
    """Diagonal state scaling ``d`` (powers of two) for one or several realizations.

    ``x = diag(d) x_b`` gives ``A_b = D^-1 A D``, ``B_b = D^-1 B``, ``C_b = C D``. With several
    systems (grid points) the elementwise largest magnitudes are balanced, so one ``d`` serves
    them all.

    Parameters
    ----------
    systems : sequence of (A, B, C)
        Realizations with the same number of states.
    iterations : int
        At most this many balancing sweeps.

    Returns
    -------
    numpy.ndarray
        The scaling ``d`` (powers of two), one entry per state.

    Examples
    --------
    >>> A = np.array([[-1.0, 1000.0], [0.0, -2.0]])
    >>> d = balance_states([(A, np.ones((2, 1)), np.ones((1, 2)))])
    >>> bool(np.abs(A[0, 1] * d[1] / d[0]) < 100)
    True
    """
    A = np.max([np.abs(s[0]) for s in systems], axis=0)
    B = np.max([np.abs(s[1]) for s in systems], axis=0)
    C = np.max([np.abs(s[2]) for s in systems], axis=0)
    n = A.shape[0]
    d = np.ones(n)
    off = A - np.diag(np.diag(A))
    for _ in range(iterations):
        Ab = off / d[:, None] * d[None, :]
        r = np.sqrt((Ab**2).sum(1) + ((B / d[:, None]) ** 2).sum(1))
        c = np.sqrt((Ab**2).sum(0) + ((C * d[None, :]) ** 2).sum(0))
        ok = (r > 0) & (c > 0)
        f = np.ones(n)
        f[ok] = 2.0 ** np.round(0.5 * np.log2(r[ok] / c[ok]))
        if np.all(f == 1.0):
            break
        d *= f
    return d


def balanced(G: StateSpace, d: np.ndarray | None = None) -> StateSpace:
    """``G`` in the coordinates ``x = diag(d) x_b`` (exact for powers of two).

    Parameters
    ----------
    G : StateSpace
    d : numpy.ndarray, optional
        The scaling; default :func:`balance_states` of ``G`` itself.

    Returns
    -------
    StateSpace
        Same groups, D and input-output map.

    Examples
    --------
    >>> G = StateSpace([[-1.0, 1000.0], [0.0, -2.0]], [[0.0], [1.0]], [[1.0, 0.0]])
    >>> Gb = balanced(G)
    >>> bool(np.allclose(Gb.freqresp([1.0]), G.freqresp([1.0])))
    True
    """
    if d is None:
        d = balance_states([(G.A, G.B, G.C)]) if G.n_states else np.ones(0)
    return G.copy(A=G.A / d[:, None] * d[None, :], B=G.B / d[:, None], C=G.C * d[None, :])
