"""The certificate of an IQC analysis: storage, multiplier weights and level on an extended system.

:class:`RobustCertificate` holds ``(X, lambda, gamma)`` for the LMI of :mod:`drake_coop.iqc.core`
and :meth:`RobustCertificate.verify` re-checks, independently of any solver, every condition of
the theorem it stands for.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from drake_coop.iqc.core import ExtendedSystem, lmi_matrix

__all__ = ["RobustCertificate"]


@dataclass
class RobustCertificate:
    """Storage X, multiplier weights and level on an extended system; :meth:`verify` re-checks.

    Attributes
    ----------
    ext : ExtendedSystem
        The system the LMI is written for.
    X : numpy.ndarray
        Storage.
    lambdas : numpy.ndarray
        One weight per atom of ``ext``.
    gamma : float
        The certified level.
    lmi_level : float, optional
        For the scaled notion the extended system already carries ``v / gamma`` and
        ``z / gamma`` (2.26) and the LMI is checked at level one; None: the LMI level is gamma.
    x_psd : bool
        ``X >= 0`` is part of the certificate (hard IQCs without a norm bound).
    """

    ext: ExtendedSystem = field(repr=False)
    X: np.ndarray = field(repr=False)
    lambdas: np.ndarray
    gamma: float
    lmi_level: float | None = None
    x_psd: bool = False

    def matrix(self) -> np.ndarray:
        """The LMI matrix at the certificate (:func:`lmi_matrix`)."""
        level = self.gamma if self.lmi_level is None else self.lmi_level
        return lmi_matrix(self.ext, self.X, self.lambdas, level**2)

    def max_eig(self) -> float:
        """The largest eigenvalue of the LMI matrix (negative: the LMI holds)."""
        return float(np.linalg.eigvalsh(self.matrix())[-1])

    def verify(self) -> bool:
        """LMI strictly negative, every lambda >= 0, the positive ones (norm bound) > 0, and the
        extended system stable (M and every filter Hurwitz)."""
        lam_ok = all(l >= 0 for l in self.lambdas) and all(
            l > 0 for l, a in zip(self.lambdas, self.ext.atoms) if a.requires_positive)
        stable = bool(np.all(np.linalg.eigvals(self.ext.A).real < 0)) if self.ext.n_states else True
        x_ok = (not self.x_psd) or (np.linalg.eigvalsh(0.5 * (self.X + self.X.T)).min() >= 0 if self.X.size else True)
        return bool(lam_ok and stable and x_ok and self.max_eig() < 0)

