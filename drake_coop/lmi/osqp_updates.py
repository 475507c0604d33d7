"""The update methods of :class:`~drake_coop.lmi.osqp_workspace.OsqpWorkspace`: a binding's new
coefficients written into the program and into the workspace's data together, or into the data at
once and the binding at :meth:`WorkspaceUpdates.sync_program` (``OsqpSettings.defer_program_writes``).

A constraint matrix may also be given *lazily*: a callable returning it (a CSC matrix on the
pattern read at set-up), called only when OSQP needs the values (the full QP,
:meth:`WorkspaceUpdates.sync_program`; called with ``entries``, indices of its stored entries in
CSC order, it returns only their values: for a screened level that keeps some of its rows), with
a second callable ``product(x)`` for ``A x`` (the screening check of its rows). Both must
describe the data of that update until the next one.
"""

from __future__ import annotations

import numpy as np

from drake_coop.errors import DimensionError

__all__ = ["WorkspaceUpdates", "update_linear_coefficients"]


def update_linear_coefficients(evaluator, A, lb, ub) -> None:
    """``evaluator.UpdateCoefficients`` of a linear constraint: ``(A, lb, ub)``, or for a
    ``LinearEqualityConstraint`` (whose method takes ``(A, b)``) ``(A, lb)`` with ``lb`` equal to ``ub``.

    Raises
    ------
    DimensionError
        Different bounds for an equality constraint.
    """
    if _is_equality(evaluator):
        if lb is not ub and not np.array_equal(lb, ub):
            raise DimensionError("update_linear_coefficients: an equality constraint needs lb == ub")
        evaluator.UpdateCoefficients(A, lb)
    else:
        evaluator.UpdateCoefficients(A, lb, ub)


def _is_equality(evaluator) -> bool:
    from pydrake.solvers import LinearEqualityConstraint

    return isinstance(evaluator, LinearEqualityConstraint)


class WorkspaceUpdates:
    """Mixin of :class:`~drake_coop.lmi.osqp_workspace.OsqpWorkspace` (its update methods)."""

    def sync_program(self) -> None:
        """Write the deferred updates (``settings.defer_program_writes``) into the program's
        bindings: afterwards they hold exactly the data OSQP was given."""
        self._materialize()
        for p in sorted(self._pending, key=str):
            if p[0] == "quad":
                e = self._qp.constraint_evaluator(p[1], "quad")
                e.UpdateCoefficients(*self._qp.quadratic_cost_values(self._data, p[1]), e.c(), p[2])
            elif p[0] == "box":
                self._qp.constraint_evaluator(p[1], "box").set_bounds(*self._qp.bounds_values(self._data, p[1]))
            else:
                update_linear_coefficients(self._qp.constraint_evaluator(p[1]),
                                           *self._qp.linear_constraint_values(self._data, p[1]))
        self._pending.clear()

    # -------------------------------------------------- updates through the workspace
    def update_quadratic_cost(self, binding, Q, b, c: float = 0.0, is_convex=None, symmetric: bool = False,
                              entries: bool = False) -> None:
        """``binding.evaluator().UpdateCoefficients(Q, b, c, is_convex)`` on the program, and the
        workspace's ``P`` and ``q`` with it (see ``OsqpSettings.reread``), from the Hessian the
        binding holds then (Drake symmetrizes ``Q``). Under ``settings.defer_program_writes`` (and the
        same ``c``) ``(Q + Q^T) / 2`` is written into the workspace's data at once and into the
        binding at :meth:`sync_program`; ``symmetric=True``: the caller guarantees ``Q`` exactly
        symmetric, and its upper triangle is written as it is (one gather); ``entries=True``: ``Q``
        holds only the entries at :meth:`hessian_entries`, in that order (deferred: one copy).
        ``Q=None``: the Hessian the binding holds stays and only ``b`` changes (OSQP is given ``q``
        alone, without a refactorization)."""
        e, st = binding.evaluator(), self.settings
        same_c = e.c() == c
        where = self._qp.locate(binding)
        keys = ("q",) if Q is None else ("P", "q")
        if (st.defer_program_writes and same_c and not (st.reread or self._need_read) and where is not None
                and where[0] == "quad" and self._qp.write_quadratic_cost(self._data, where[1], Q, b,
                                                                         symmetrize=not symmetric, entries=entries)):
            self._dirty.update(keys)                    # symmetrized: the Hessian Drake would hold
            self._pending.add(("quad", where[1], is_convex))
            return
        deferred = False
        if where is not None and where[0] == "quad":
            kept = {p for p in self._pending if p[:2] != ("quad", where[1])}
            deferred, self._pending = len(kept) < len(self._pending), kept
        if Q is None:                                   # a deferred Hessian: the data's, as sync would write it
            e.UpdateCoefficients(self._qp.quadratic_cost_values(self._data, where[1])[0] if deferred else e.Q(),
                                 b, c, is_convex)
            self._write(self._qp.write_quadratic_cost, binding, "quad", keys, same_c, None, b)
            return
        if entries:                                     # the matrix from its upper triangle's entries
            idx = self.hessian_entries(binding)
            n = int(np.sqrt(e.Q().size))
            U = np.zeros(n * n)
            U[idx] = Q
            U = U.reshape(n, n)
            Q = U + np.triu(U, 1).T
        e.UpdateCoefficients(Q, b, c, is_convex)
        self._write(self._qp.write_quadratic_cost, binding, "quad", ("P", "q"), same_c, e.Q(), b)

    def update_linear_constraint(self, binding, A, lb, ub, product=None) -> None:
        """``binding.evaluator().UpdateCoefficients(A, lb, ub)`` on the program, and the workspace's
        rows of ``A``, ``l`` and ``u`` with it. A scipy CSC ``A`` on the pattern the workspace read
        is written directly (the binding deferred to :meth:`sync_program` under
        ``settings.defer_program_writes``); anything else is read from the program at the next
        solve. ``A`` may be a callable returning the matrix, with ``product(x)`` the rows' ``A x`` for
        the binding's variables ``x`` (see the module docstring): evaluated when needed (under
        ``settings.defer_program_writes``; otherwise at once). An equality constraint takes
        ``lb == ub`` (a :class:`~drake_coop.errors.DimensionError` otherwise)."""
        st = self.settings
        where = self._qp.locate(binding)
        if lb is not ub and self._is_equality(binding) and not np.array_equal(lb, ub):
            raise DimensionError("update_linear_constraint: an equality constraint needs lb == ub")
        deferrable = (st.defer_program_writes and not (st.reread or self._need_read) and where is not None
                      and where[0] == "cons")
        if callable(A) and deferrable and product is not None:
            self._qp.write_linear_constraint(self._data, where[1], None, lb, ub)
            self._lazy[where[1]] = (A, product)
            self._dirty.add("lu")
            self._pending.add(("cons", where[1]))
            return
        if where is not None and where[0] == "cons":
            self._lazy.pop(where[1], None)              # superseded
        if callable(A):
            A = A()
        if (st.defer_program_writes and not (st.reread or self._need_read) and where is not None
                and where[0] == "cons" and self._qp.write_linear_constraint(self._data, where[1], A, lb, ub)):
            self._dirty.update(("A", "lu"))
            self._pending.add(("cons", where[1]))       # the binding at sync_program
            return
        if where is not None and where[0] == "cons":
            self._pending.discard(("cons", where[1]))   # superseded by this write
        update_linear_coefficients(binding.evaluator(), A, lb, ub)
        self._write(self._qp.write_linear_constraint, binding, "cons", ("A", "lu"), True, A, lb, ub)

    def _is_equality(self, binding) -> bool:
        """Whether ``binding`` is a linear equality constraint, kept per binding (the LMPC updates its
        rows every step: the type check, a pybind call and an isinstance, cost ~3 us each time)."""
        hit = self._equality.get(id(binding))
        if hit is None or hit[0] is not binding:            # (the binding kept: its id is not reused)
            hit = self._equality[id(binding)] = (binding, _is_equality(binding.evaluator()))
        return hit[1]

    def set_bounds(self, binding, lb, ub) -> None:
        """``binding.evaluator().set_bounds(lb, ub)`` of a bounding box, and the workspace's rows (the
        binding's at :meth:`sync_program` under ``settings.defer_program_writes``)."""
        st = self.settings
        where = self._qp.locate(binding)
        if (st.defer_program_writes and not (st.reread or self._need_read) and where is not None
                and where[0] == "box" and self._qp.write_bounds(self._data, where[1], lb, ub)):
            self._dirty.add("lu")
            self._pending.add(("box", where[1]))
            return
        if where is not None and where[0] == "box":
            self._pending.discard(("box", where[1]))
        binding.evaluator().set_bounds(lb, ub)
        self._write(self._qp.write_bounds, binding, "box", ("lu",), True, lb, ub)

    def _write(self, write, binding, kind: str, keys, ok: bool, *values) -> None:
        if self.settings.reread or self._need_read:
            return                                          # the next solve reads the program
        where = self._qp.locate(binding)
        if ok and where is not None and where[0] == kind and write(self._data, where[1], *values):
            self._dirty.update(keys)
        else:                                               # shared entries, another pattern, ...
            self._need_read = True


    def hessian_entries(self, binding):
        """Flat (C-order) indices into the quadratic cost ``binding``'s ``Q`` of the entries that
        ``update_quadratic_cost(..., entries=True)`` takes, in that order (None: not available)."""
        where = self._qp.locate(binding)
        return self._qp.hessian_entries(where[1]) if where is not None and where[0] == "quad" else None

    def _materialize(self) -> None:
        """Evaluate the lazy constraint matrices into the data, to be passed to every solver."""
        if not self._lazy:
            return
        for k, (fill, _) in self._lazy.items():
            if not self._qp.write_linear_constraint(self._data, k, fill(), None, None):
                raise DimensionError(f"OsqpWorkspace: the lazy matrix of linear constraint {k} is not on the "
                                     f"pattern read at set-up")
        self._lazy = {}
        self._full_pending.add("A")
        for sc in self.screens:
            sc.pending.add("A")

    def _covered_rows(self, scaled: bool) -> list:
        """``(r0, r1, f)`` for each lazy constraint: its rows and ``f(x)`` their ``A x`` at the full
        (``scaled``: OSQP's scaled) variables."""
        out = []
        for k, (_, product) in self._lazy.items():
            v = self._qp.constraint_variables[k]
            s = self.variable_scale
            if scaled:
                f = lambda x, p=product, v=v, s=s: p((x * s).take(v))      # noqa: E731
            elif self._vars_in_order[k]:
                f = product                                                 # all variables, in order
            else:
                f = lambda x, p=product, v=v: p(x.take(v))                 # noqa: E731
            out.append((self._qp.row_offsets[k], self._qp.row_offsets[k + 1], f))
        return out
