"""The LMI problem builder: variables, affine LMIs, a linear objective, over MathematicalProgram.

Declare what, then how::

    prob = LmiProblem("bounded real")
    X = prob.symmetric(n, "X")
    g = prob.scalar("gamma2")
    prob.add_lmi(bmat([[he(X @ A) + C.T @ C, X @ B + C.T @ D],
                       [None, D.T @ D - g * np.eye(m)]]), "<=")   # None: filled symmetric
    prob.minimize(g)
    result = prob.solve()

Every LMI is kept as sparse affine data (:class:`AffineMatrix`), which is what the certificate
re-evaluates; :meth:`LmiProblem.to_program` writes the same data into a pydrake
``MathematicalProgram`` (small LMIs as ``LinearMatrixInequalityConstraint``, large ones as a
PSD slack matrix tied by one sparse linear equality, which keeps the program sparse; large LMIs in
few variables stay LinearMatrixInequalityConstraints, see DENSE_LMI_ENTRIES).
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from drake_coop.errors import DimensionError, OptionError
from drake_coop.lmi.affine import AffineMatrix, bmat

__all__ = ["LmiProblem", "Variable", "LmiConstraint", "ProgramData", "upper_triangle"]

#: LMIs up to this size go to Drake as LinearMatrixInequalityConstraint (dense F_i).
SMALL_LMI = 10
#: larger LMIs too, when their dense coefficient matrices hold at most this many entries (few
#: variables: the frequency-grid SDPs of :mod:`drake_coop.iqc.kyp`, 9-13 variables on blocks of
#: 16-24 rows, where the slack form's PSD matrix variables and their elimination cost more than the
#: solve: 0.47 s of extraction per SDP on Table 2.4 row 1's lumped loop)
DENSE_LMI_ENTRIES = 100_000


def _coef(e: AffineMatrix, N: int) -> sp.csc_matrix:
    """The coefficient matrix of e padded to N variables, in CSC form."""
    c = sp.csr_matrix(e.coef)
    c = sp.csr_matrix((c.data, c.indices, c.indptr), shape=(c.shape[0], N))
    return c.tocsc()


def _constant_rows(const, name, problem, sense):
    """A linear constraint without variables holds or makes the problem infeasible."""
    c = np.ravel(const)
    bad = np.any(c < -1e-9) if sense == ">=" else np.any(np.abs(c) > 1e-9)
    if bad:
        from drake_coop.errors import InfeasibleError

        raise InfeasibleError(f"linear constraint {name!r} of problem {problem!r} involves no variable and is violated")


@functools.lru_cache(maxsize=64)
def upper_triangle(n: int) -> tuple:
    """``np.triu_indices(n)``, read-only and cached (the order of a symmetric variable's entries)."""
    iu, ju = np.triu_indices(n)
    iu.setflags(write=False)
    ju.setflags(write=False)
    return iu, ju


@dataclass(frozen=True)
class Variable:
    """A named block of decision variables (indices into the decision vector)."""

    name: str
    shape: tuple
    kind: str  # "symmetric" | "full" | "scalar"
    indices: np.ndarray = field(repr=False)
    expr: AffineMatrix = field(repr=False)

    def value(self, x) -> np.ndarray:
        """The variable's value in the decision vector x (read off its indices)."""
        x = np.asarray(x, dtype=float).ravel()
        if self.kind == "scalar":
            return float(x[self.indices[0]])
        if self.kind == "full":
            return x[self.indices].reshape(self.shape)
        n = self.shape[0]
        iu, ju = upper_triangle(n)
        V = np.zeros((n, n))
        V[iu, ju] = x[self.indices]
        V[ju, iu] = x[self.indices]
        return V


@dataclass
class LmiConstraint:
    """``F(x) >= margin * I`` (``sense=">="``) or ``F(x) <= -margin * I`` (``"<="``), stored as
    the normalized ``G(x) = +-F(x) -+ margin I >= 0``."""

    name: str
    G: AffineMatrix
    margin: float
    sense: str

    @property
    def size(self) -> int:
        return self.G.shape[0]

    def min_eig(self, x) -> float:
        V = self.G.value(x)
        V = 0.5 * (V + V.T)
        return float(np.linalg.eigvalsh(V)[0]) if V.size else np.inf

    def scale(self, x) -> float:
        V = self.G.value(x)
        return float(max(1.0, np.max(np.abs(V)))) if V.size else 1.0


@dataclass
class ProgramData:
    """A built MathematicalProgram and the map from our decision vector to its variables."""

    prog: object
    x: np.ndarray  # pydrake decision variables for our x, in order
    build_s: float
    slack_bindings: list


class LmiProblem:
    """A semidefinite program in LMI form over a decision vector x."""

    def __init__(self, name: str = "lmi"):
        self.name = name
        self.num_vars = 0
        self.variables: dict[str, Variable] = {}
        self.lmis: list[LmiConstraint] = []
        self.linear: list[tuple[str, AffineMatrix]] = []  # rows r(x) >= 0
        self.equalities: list[tuple[str, AffineMatrix]] = []  # rows e(x) == 0
        self.objective: AffineMatrix | None = None
        self.user_build_start = time.perf_counter()

    # -------------------------------------------------------------- variables
    def _new(self, count):
        idx = np.arange(self.num_vars, self.num_vars + count)
        self.num_vars += count
        return idx

    def _register(self, name, shape, kind, idx, expr):
        if name in self.variables:
            raise DimensionError(f"LmiProblem {self.name!r}: variable {name!r} declared twice")
        v = Variable(name, shape, kind, idx, expr)
        self.variables[name] = v
        return expr

    def symmetric(self, n: int, name: str) -> AffineMatrix:
        """A symmetric n x n matrix variable (n(n+1)/2 scalars)."""
        n = int(n)
        if n < 1:
            raise DimensionError(f"symmetric variable {name!r}: size must be >= 1, got {n}")
        cnt = n * (n + 1) // 2
        idx = self._new(cnt)
        iu, ju = np.triu_indices(n)
        rows = np.concatenate([iu * n + ju, ju * n + iu])
        cols = np.concatenate([idx, idx])
        keep = np.concatenate([np.ones(cnt, bool), iu != ju])
        coef = sp.csr_matrix((np.ones(keep.sum()), (rows[keep], cols[keep])), shape=(n * n, self.num_vars))
        expr = AffineMatrix(np.zeros((n, n)), coef, self)
        return self._register(name, (n, n), "symmetric", idx, expr)

    def full(self, m: int, n: int, name: str) -> AffineMatrix:
        """An unstructured m x n matrix variable."""
        idx = self._new(int(m) * int(n))
        coef = sp.csr_matrix((np.ones(idx.size), (np.arange(idx.size), idx)), shape=(idx.size, self.num_vars))
        expr = AffineMatrix(np.zeros((m, n)), coef, self)
        return self._register(name, (int(m), int(n)), "full", idx, expr)

    def scalar(self, name: str) -> AffineMatrix:
        """A scalar variable, as a 1x1 AffineMatrix (``s * M`` scales a constant matrix)."""
        idx = self._new(1)
        coef = sp.csr_matrix(([1.0], ([0], idx)), shape=(1, self.num_vars))
        expr = AffineMatrix(np.zeros((1, 1)), coef, self)
        return self._register(name, (1, 1), "scalar", idx, expr)

    def constant(self, M) -> AffineMatrix:
        return AffineMatrix(M, None, self)

    # ------------------------------------------------------------ constraints
    def add_lmi(self, F, sense: str = "<=", margin: float = 0.0, name: str | None = None, *,
                symmetric: bool = False) -> LmiConstraint:
        """``F(x) <= -margin I`` or ``F(x) >= margin I``. F must be square; it is symmetrized
        after checking that it is symmetric to 1e-9 (a ``None`` lower block in :func:`bmat` may be
        given as the transpose automatically with :func:`sym_bmat`). ``symmetric=True``: the
        caller has made F exactly symmetric (its constant and every coefficient matrix), and the
        check and symmetrization are skipped (a program of thousands of small LMIs builds faster)."""
        F = AffineMatrix.lift(F, self)
        m, n = F.shape
        name = name or f"lmi{len(self.lmis)}"
        if m != n:
            raise DimensionError(f"LMI {name!r} must be square, got {F.shape}")
        if sense not in ("<=", ">="):
            raise OptionError(f"LMI {name!r}: sense must be '<=' or '>=', got {sense!r}")
        if symmetric:   # one new matrix: the sign and the margin on the constant
            sign = -1.0 if sense == "<=" else 1.0
            G = AffineMatrix(sign * F.const - margin * np.eye(m), sign * F.coef, self)
            c = LmiConstraint(name, G, float(margin), sense)
            self.lmis.append(c)
            return c
        FT = F.T  # once, for the check and the symmetric part
        asym = F - FT
        if np.max(np.abs(asym.const), initial=0) > 1e-9 or (asym.coef.nnz and np.max(np.abs(asym.coef.data)) > 1e-9):
            raise DimensionError(f"LMI {name!r} is not symmetric")
        G = 0.5 * (F + FT)  # F.symmetric_part()
        G = -G if sense == "<=" else G
        if margin:
            G = AffineMatrix(G.const - margin * np.eye(m), G.coef, self)
        c = LmiConstraint(name, G, float(margin), sense)
        self.lmis.append(c)
        return c

    def add_linear(self, expr, sense: str, bound=0.0, name: str | None = None):
        """Elementwise ``expr <= bound``, ``expr >= bound`` or ``expr == bound``."""
        e = AffineMatrix.lift(expr, self) - bound
        name = name or f"lin{len(self.linear) + len(self.equalities)}"
        if sense == "<=":
            self.linear.append((name, -e))
        elif sense == ">=":
            self.linear.append((name, e))
        elif sense == "==":
            self.equalities.append((name, e))
        else:
            raise OptionError(f"linear constraint {name!r}: sense must be <=, >= or ==")

    def minimize(self, expr):
        e = AffineMatrix.lift(expr, self)
        if e.shape != (1, 1):
            raise DimensionError(f"objective must be a scalar, got shape {e.shape}")
        self.objective = e

    def with_lmis(self, lmis) -> "LmiProblem":
        """A new problem: this one's variables, constraints and objective (shared, not copied) plus the
        LmiConstraints ``lmis`` (over the same variables). This problem is left as it is."""
        p = LmiProblem.__new__(LmiProblem)
        p.__dict__.update(self.__dict__)
        p.lmis = list(self.lmis) + list(lmis)
        p.linear = list(self.linear)
        p.equalities = list(self.equalities)
        return p

    # -------------------------------------------------------------- building
    def to_program(self) -> ProgramData:
        """Write the problem into a pydrake MathematicalProgram (timed: ``build_s``)."""
        from pydrake.solvers import MathematicalProgram

        t0 = time.perf_counter()
        prog = MathematicalProgram()
        x = prog.NewContinuousVariables(self.num_vars, "x") if self.num_vars else np.zeros(0, object)
        N = self.num_vars
        slacks = []
        for c in self.lmis:
            G = c.G
            m = G.shape[0]
            # only the columns that appear (O(nnz), not O(number of variables): large programs hold
            # thousands of small LMIs over ~1e5 variables)
            csr = sp.csr_matrix(G.coef)
            used = np.unique(csr.indices)
            coef = csr[:, used].tocsc() if used.size else None
            if used.size == 0:
                # a constant LMI (e.g. a projection that eliminated every variable): it holds or
                # the problem is infeasible; either way nothing goes to the solver
                lo = float(np.linalg.eigvalsh(0.5 * (G.const + G.const.T))[0]) if m else 0.0
                if lo < -1e-9 * max(1.0, float(np.abs(G.const).max(initial=0.0))):
                    from drake_coop.errors import InfeasibleError

                    raise InfeasibleError(f"LMI {c.name!r} of problem {self.name!r} involves no variable and is "
                                          f"violated (min eigenvalue {lo:.3e})")
                continue
            if m <= SMALL_LMI or used.size * m * m <= DENSE_LMI_ENTRIES:
                dense = coef.toarray()  # one extraction (coef holds the used columns only)
                F = [G.const] + [dense[:, t].reshape(m, m) for t in range(used.size)]
                prog.AddLinearMatrixInequalityConstraint(F, x[used])
            else:
                S = prog.NewSymmetricContinuousVariables(m, f"S_{c.name}")
                b = prog.AddPositiveSemidefiniteConstraint(S)
                iu, ju = np.tril_indices(m)
                rows = iu * m + ju
                sub = coef.tocsr()[rows]
                # svec(S) - sum_k x_k svec(G_k) = svec(G_0)
                Aeq = sp.hstack([sp.identity(rows.size, format="csc"), -sub], format="csc")
                svars = np.array([S[i, j] for i, j in zip(iu, ju)])
                prog.AddLinearEqualityConstraint(Aeq, G.const[iu, ju], np.concatenate([svars, x[used]]))
                slacks.append(b)
        for name, e in self.linear:
            csr = sp.csr_matrix(e.coef)
            used = np.unique(csr.indices)
            if used.size == 0:
                _constant_rows(e.const, name, self.name, ">=")
                continue
            prog.AddLinearConstraint(csr[:, used].toarray(), -e.const.ravel(), np.full(e.const.size, np.inf),
                                     x[used])
        for name, e in self.equalities:
            csr = sp.csr_matrix(e.coef)
            used = np.unique(csr.indices)
            if used.size == 0:
                _constant_rows(e.const, name, self.name, "==")
                continue
            prog.AddLinearEqualityConstraint(csr[:, used].tocsc(), -e.const.ravel(), x[used])
        if self.objective is not None:
            obj = self.objective
            a = np.zeros(N)
            a[: obj.nvar] = obj.coef.toarray().ravel()
            prog.AddLinearCost(a, float(obj.const[0, 0]), x)
        return ProgramData(prog, x, time.perf_counter() - t0, slacks)

    def solve(self, options=None):
        """Solve with the backend policy of :mod:`drake_coop.lmi.solver` (see ``SolveOptions``)."""
        from drake_coop.lmi.solver import solve

        return solve(self, options)

    # ------------------------------------------------------------ reporting
    def size_summary(self) -> dict:
        return {
            "variables": self.num_vars,
            "lmis": [c.size for c in self.lmis],
            "linear_rows": int(sum(e.const.size for _, e in self.linear)),
            "equality_rows": int(sum(e.const.size for _, e in self.equalities)),
        }
