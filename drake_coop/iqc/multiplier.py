"""IQC multipliers: the common interface of every multiplier family.

A multiplier describes an uncertainty ``d = Delta(v)`` (``n_v`` inputs, ``n_d`` outputs) by the
frequency-domain IQC (2.7)

    int [v^; d^]^* Pi(jw) [v^; d^] dw >= 0,

and carries a factorization ``Pi = Psi^* P Psi`` (2.8) with a stable filter ``Psi`` whose inputs
are the groups ``v`` then ``d`` and whose output group is ``z_psi``. In analysis a multiplier
enters scaled by a decision variable ``lambda_k >= 0`` (2.22); ``Pi(jw)`` is computed from its
closed form, independently of the factorization, so tests can check one against the other.

Each family lives in its own module (norm_bound, sector, zames_falb, slowly_varying, delay);
:class:`Repeated` enlarges any multiplier to ``count`` independent channels (2.55)/(3.63).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from drake_coop.errors import DimensionError
from drake_coop.linear.statespace import StateSpace, append

__all__ = ["Multiplier", "Repeated", "factor_response"]


def factor_response(psi: StateSpace, P: np.ndarray, omega) -> np.ndarray:
    """``Psi(jw)^* P Psi(jw)`` for each omega: array (len(omega), n, n)."""
    F = psi.freqresp(omega)
    return np.einsum("fki,kl,flj->fij", F.conj(), P, F)


class Multiplier(ABC):
    """One IQC multiplier Pi for an ``n_v -> n_d`` uncertainty channel.

    Subclasses implement :meth:`factor` and :meth:`pi`, and set ``n_v``, ``n_d``, ``name`` and
    the class flags below.

    Attributes
    ----------
    hard : bool
        The factorization gives a *hard* IQC (``int_0^T z_psi' P z_psi dt >= 0`` for all T).
    requires_positive : bool
        Its lambda must be strictly positive (the norm-bound multiplier, which supplies
        ``Pi_11 > 0`` to the combined multiplier).
    semidefinite_blocks : bool
        ``Pi_11(jw) >= 0`` and ``Pi_22(jw) <= 0`` at every frequency. A norm bound beside
        multipliers with this property gives the combined multiplier ``Pi_11 > 0`` and
        ``Pi_22 < 0`` for any weights, the condition under which the storage X needs no sign
        (Seiler 2015); False (the default) when the multiplier does not guarantee it.
    """

    n_v: int = 1
    n_d: int = 1
    name: str = "multiplier"
    hard: bool = True
    requires_positive: bool = False
    semidefinite_blocks: bool = False

    @abstractmethod
    def factor(self) -> tuple[StateSpace, np.ndarray]:
        """``(Psi, P)``: Psi stable with inputs ``{"v": n_v, "d": n_d}``, output ``z_psi``."""

    @abstractmethod
    def pi(self, omega) -> np.ndarray:
        """Closed-form ``Pi(j omega)``: complex array (len(omega), n_v + n_d, n_v + n_d)."""

    # ------------------------------------------------------------------ helpers
    @property
    def size(self) -> int:
        return self.n_v + self.n_d

    def blocks(self, omega):
        """``(Pi_11, Pi_12, Pi_22)`` over omega, partitioned as in (3.19)."""
        Pi = self.pi(omega)
        nv = self.n_v
        return Pi[:, :nv, :nv], Pi[:, :nv, nv:], Pi[:, nv:, nv:]

    def repeat(self, count: int) -> "Repeated":
        """The multiplier enlarged to ``count`` channels by diagonal repetition (2.55)."""
        return Repeated(self, count)

    def _check_psi(self, psi: StateSpace, P: np.ndarray):
        if list(psi.inputs) != ["v", "d"] or psi.inputs["v"] != self.n_v or psi.inputs["d"] != self.n_d:
            raise DimensionError(f"{self.name}: Psi must have inputs v ({self.n_v}) then d ({self.n_d}), "
                                 f"got {dict(psi.inputs)}")
        if P.shape != (psi.n_outputs, psi.n_outputs) or not np.allclose(P, P.T):
            raise DimensionError(f"{self.name}: P must be symmetric {psi.n_outputs}x{psi.n_outputs}, got {P.shape}")
        return psi, P

    def __repr__(self):
        return f"<{type(self).__name__} {self.name} v:{self.n_v} d:{self.n_d}>"


class Repeated(Multiplier):
    """``count`` copies of one multiplier on a diagonal channel ``diag(Delta_1, ..., Delta_count)``.

    Frequency domain: the (2.55) enlargement, each block of Pi repeated on the diagonal. The
    factorization is the block-diagonal stack of the copies' filters, with the inputs regrouped
    so that all ``v`` come first, then all ``d``. ``independent=True`` (the default) gives each
    copy its own lambda in the analysis (valid because each channel satisfies its own IQC);
    ``False`` shares one lambda, as the dissertation does.
    """

    def __init__(self, base: Multiplier, count: int, independent: bool = True):
        count = int(count)
        if count < 1:
            raise DimensionError(f"Repeated: count must be >= 1, got {count}")
        self.base, self.count, self.independent = base, count, bool(independent)
        self.n_v, self.n_d = base.n_v * count, base.n_d * count
        self.name = f"{base.name} x{count}"
        self.hard = base.hard
        self.requires_positive = base.requires_positive
        self.semidefinite_blocks = base.semidefinite_blocks

    def copies(self) -> list[Multiplier]:
        return [self.base] * self.count

    def factor(self):
        psi, P = self.base.factor()
        stack = append(*[psi.rename(inputs={"v": f"v{k}", "d": f"d{k}"}, outputs={"z_psi": f"z{k}"})
                         for k in range(self.count)])
        order_in = [f"v{k}" for k in range(self.count)] + [f"d{k}" for k in range(self.count)]
        sub = stack.subsystem(outputs=None, inputs=order_in)
        nv, nd = self.base.n_v, self.base.n_d
        out = StateSpace(sub.A, sub.B, sub.C, sub.D, inputs={"v": nv * self.count, "d": nd * self.count},
                         outputs={"z_psi": sub.n_outputs}, name=self.name)
        from scipy.linalg import block_diag

        return self._check_psi(out, block_diag(*([P] * self.count)))

    def pi(self, omega):
        base = self.base.pi(omega)
        nv, nd, c = self.base.n_v, self.base.n_d, self.count
        out = np.zeros((base.shape[0], self.size, self.size), complex)
        for k in range(c):
            iv = slice(k * nv, (k + 1) * nv)
            idd = slice(c * nv + k * nd, c * nv + (k + 1) * nd)
            out[:, iv, iv] = base[:, :nv, :nv]
            out[:, iv, idd] = base[:, :nv, nv:]
            out[:, idd, iv] = base[:, nv:, :nv]
            out[:, idd, idd] = base[:, nv:, nv:]
        return out
