"""OSQP's compiled solver called through the osqp package's extension module, without its Python
wrapper.

``osqp.OSQP`` (osqp >= 1.0) wraps the extension's ``OSQPSolver``; on every ``update`` it looks the
constant ``OSQP_INFTY`` up through ``importlib`` (twice) and keeps a cache for derivatives, and on
every ``solve`` it copies all of the solver's info fields into a new namespace. On the LMPC's
small QPs that is 10-40 us a step, a tenth of OSQP's own time. :class:`NativeOsqp` makes the same
calls on the same compiled solver (the extension's public classes ``CSC``, ``OSQPSettings``,
``OSQPSolver``) and nothing else: set-up as ``osqp.OSQP.setup`` does it (upper triangle of ``P``,
sorted CSC, bounds clipped to +-``OSQP_INFTY``, settings by name, ``rho`` applied after set-up),
updates, warm start, solve, settings.

Examples
--------
>>> import numpy as np, scipy.sparse as sp
>>> s = NativeOsqp(sp.csc_matrix(np.diag([2.0, 4.0])), np.array([-2.0, 0.0]), sp.identity(2, format="csc"),
...                np.full(2, -0.5), np.full(2, 0.5), eps_abs=1e-8, eps_rel=1e-8, verbose=False)
>>> info = s.solve()
>>> info.status_val, np.round(s.x(), 6).tolist()
(1, [0.5, 0.0])
"""

from __future__ import annotations

import importlib
import sys

import numpy as np
import scipy.sparse

from drake_coop.errors import OptionError

__all__ = ["NativeOsqp", "solve_polished"]

_RENAMED = {"polish": "polishing", "warm_start": "warm_starting"}


class NativeOsqp:
    """One OSQP solver of the ``builtin`` algebra (QDLDL), set up once.

    Parameters
    ----------
    P, A : scipy.sparse matrices
        ``P`` symmetric or upper triangular (n x n), ``A`` (m x n).
    q, l, u : array_like
    **settings
        OSQP settings by their OSQP names (``eps_abs``, ``polishing``, ``rho``, ...).
    """

    def __init__(self, P, q, A, l, u, **settings):
        self.ext = ext = importlib.import_module("osqp.ext_builtin")
        if ext.OSQP_USE_FLOAT or ext.OSQP_USE_LONG:     # pragma: no cover - the wheels use double, int32
            raise OptionError("NativeOsqp: this osqp build does not use float64 values and int32 indices")
        self.infinity = float(ext.OSQP_INFTY)
        P = scipy.sparse.triu(scipy.sparse.csc_matrix(P, dtype=float), format="csc")
        A = scipy.sparse.csc_matrix(A, dtype=float)
        P.sort_indices()
        A.sort_indices()
        self.m, self.n = A.shape
        self.settings = ext.OSQPSettings()
        ext.osqp_set_default_settings(self.settings)
        rho = self._set(settings)
        self.solver = ext.OSQPSolver(ext.CSC(P), np.asarray(q, float), ext.CSC(A), self._lower(l), self._upper(u),
                                     self.m, self.n, self.settings)
        if rho is not None:
            self.solver.update_rho(rho)

    def _set(self, settings: dict):
        """Write ``settings`` into the settings object; returns ``rho`` if given (applied apart)."""
        for k, v in settings.items():
            k = _RENAMED.get(k, k)
            if not hasattr(self.settings, k) or k.startswith("_"):
                raise OptionError(f"NativeOsqp: unknown OSQP setting {k!r}")
            setattr(self.settings, k, v)
        return settings.get("rho")

    def _lower(self, l):
        return np.maximum(np.asarray(l, float), -self.infinity)

    def _upper(self, u):
        return np.minimum(np.asarray(u, float), self.infinity)

    def update(self, q=None, l=None, u=None, Px=None, Ax=None) -> None:
        """New ``q``, ``l``, ``u`` and values of ``P`` (upper triangle) and ``A`` on the set-up's
        patterns (None: unchanged). New matrix values refactorize the KKT matrix once."""
        if q is not None or l is not None or u is not None:
            self.solver.update_data_vec(q, None if l is None else self._lower(l), None if u is None else self._upper(u))
        if Px is not None or Ax is not None:
            self.solver.update_data_mat(Px, None, Ax, None)

    def update_settings(self, **settings) -> None:
        rho = self._set(settings)
        if rho is not None:
            self.solver.update_rho(rho)
        self.solver.update_settings(self.settings)

    def warm_start(self, x=None, y=None) -> None:
        self.solver.warm_start(x, y)

    def solve(self):
        """Solve; returns OSQP's info (``status_val``, ``iter``, ``obj_val``, ``status_polish`` ...)."""
        self.solver.solve()
        return self.solver.info

    def x(self) -> np.ndarray:
        """A copy of the last primal solution."""
        return np.array(self.solver.solution.x, float)

    def y(self) -> np.ndarray:
        """A copy of the last dual solution."""
        return np.array(self.solver.solution.y, float)


class _Silent:
    """A stdout that drops what OSQP prints regardless of ``verbose``."""

    def write(self, text):
        return len(text)

    def flush(self):
        pass


_SILENT = _Silent()


def solve_polished(osqp: NativeOsqp, settings):
    """OSQP's solve, retried from its own iterate at tighter tolerances while polishing fails
    (``settings.polish_retries``, ``retry_factor``: an
    :class:`~drake_coop.lmi.osqp_settings.OsqpSettings`); ``(OSQP's info, total iterations,
    retries)``. OSQP's "Polishing not needed" (printed regardless of ``verbose``) is dropped."""
    st, stdout = settings, sys.stdout
    sys.stdout = _SILENT                            # (contextlib.redirect_stdout, without its objects)
    try:
        info = osqp.solve()
        iterations, k = int(info.iter), 0
        while st.polishing and info.status_polish < 0 and k < st.polish_retries:
            f = st.retry_factor ** (k + 1)
            if max(info.prim_res, info.dual_res) <= st.eps_abs * f:
                break                               # as accurate as a retry would stop at
            k += 1
            osqp.update_settings(eps_abs=st.eps_abs * f, eps_rel=st.eps_rel * f)
            osqp.warm_start(osqp.x(), osqp.y())
            info = osqp.solve()
            iterations += int(info.iter)
        if k:
            osqp.update_settings(eps_abs=st.eps_abs, eps_rel=st.eps_rel)
    finally:
        sys.stdout = stdout
    return info, iterations, k
