"""Continuous-time state-space systems with named input and output groups.

A :class:`StateSpace` is ``x' = A x + B u, y = C x + D u`` where the input vector ``u`` is the
concatenation of named *groups* (``w1``, ``w``, ``d``, ``u`` ...) and so is the output vector.
LFTs (:meth:`StateSpace.lft_lower`, :meth:`StateSpace.lft_upper`) are made by group name, never
by index; the other interconnections (series, feedback, connect by name, static junctions) are in
:mod:`drake_coop.linear.interconnect`, the group bookkeeping in :mod:`drake_coop.linear.groups`.

Stacked systems (see :func:`append`) keep group names distinct with an index suffix,
``"z[3]"``; :meth:`StateSpace.family` lists the members of such a family in order.
"""

from __future__ import annotations

from typing import Iterable, Mapping, Sequence

import numpy as np
from scipy.linalg import block_diag

from drake_coop.errors import DimensionError, GroupError, NotWellPosedError
from drake_coop.linear.spectrum import block_eigvals
from drake_coop.linear.groups import (DEFAULT_INPUT, DEFAULT_OUTPUT, FAMILY_PATTERN, as_matrix, check_magnitudes,
                                     check_real, group_offsets, parse_groups)

__all__ = ["StateSpace", "append", "static_gain", "as_system"]


class StateSpace:
    """A continuous-time LTI system with named signal groups.

    Parameters
    ----------
    A, B, C, D : array_like
        State-space matrices; ``D`` may be omitted (zero).
    inputs, outputs : mapping of str to int, optional
        Ordered group names and sizes; by default one group ``"u"`` (inputs) and ``"y"``
        (outputs) holding every signal.
    states : sequence of str, optional
        Names of the states (documentation and Drake port naming only).
    name : str, optional
        Name used in error messages and Drake diagrams.

    Examples
    --------
    >>> G = StateSpace([[-1.0]], [[1.0, 2.0]], [[1.0], [3.0]], [[0, 0], [0, 1]],
    ...                inputs={"w1": 1, "w": 1}, outputs={"z1": 1, "z": 1})
    >>> G["z", "w"].D
    array([[1.]])
    >>> G.n_states, G.n_inputs, G.n_outputs
    (1, 2, 2)
    """

    __array_priority__ = 1000

    def __init__(self, A, B, C, D=None, *, inputs=None, outputs=None, states=None, name=""):
        owner = f"system {name!r}: " if name else ""
        check_real(owner, A=A, B=B, C=C, D=D)
        A = np.zeros((0, 0)) if A is None else np.asarray(A, dtype=float)
        if A.size == 0:
            A = np.zeros((0, 0))
        A = as_matrix("A", A, owner=owner) if A.size else A
        n = A.shape[0]
        if A.shape != (n, n):
            raise DimensionError(f"{owner}A must be square, got shape {A.shape}")
        B = np.asarray(B, dtype=float)
        C = np.asarray(C, dtype=float)
        if n == 0:
            for label, M, axis in (("B", B, 0), ("C", C, 1)):  # a B or C given for no states is a mistake
                if M.ndim == 2 and M.shape[axis] != 0:
                    raise DimensionError(f"{owner}{label} must have {'0 rows' if axis == 0 else '0 columns'} "
                                         f"(the system has no states), got shape {M.shape}")
            m = int(B.shape[1]) if B.ndim == 2 else (np.asarray(D).shape[1] if D is not None else 0)
            p = int(C.shape[0]) if C.ndim == 2 else (np.asarray(D).shape[0] if D is not None else 0)
            B = np.zeros((0, m))
            C = np.zeros((p, 0))
        else:
            B = as_matrix("B", B, rows=n, owner=owner)
            C = as_matrix("C", C, cols=n, owner=owner)
        m, p = B.shape[1], C.shape[0]
        D = np.zeros((p, m)) if D is None else as_matrix("D", D, rows=p, cols=m, owner=owner)
        check_magnitudes(owner, A=A, B=B, C=C, D=D)
        self.A, self.B, self.C, self.D = A, B, C, D
        self.name = str(name)
        self.inputs = parse_groups(inputs, m, "input", DEFAULT_INPUT, owner)
        self.outputs = parse_groups(outputs, p, "output", DEFAULT_OUTPUT, owner)
        if states is not None:
            states = [str(s) for s in states]
            if len(states) != n:
                raise DimensionError(f"{owner}{len(states)} state names given for {n} states")
        self.states = states
        self._in_off = group_offsets(self.inputs)
        self._out_off = group_offsets(self.outputs)

    # ------------------------------------------------------------------ basics
    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    @property
    def n_inputs(self) -> int:
        return self.B.shape[1]

    @property
    def n_outputs(self) -> int:
        return self.C.shape[0]

    @property
    def shape(self):
        """(outputs, inputs), as for a transfer matrix."""
        return (self.n_outputs, self.n_inputs)

    def __repr__(self):
        ins = ", ".join(f"{k}:{v}" for k, v in self.inputs.items())
        outs = ", ".join(f"{k}:{v}" for k, v in self.outputs.items())
        nm = f" {self.name!r}" if self.name else ""
        return f"<StateSpace{nm} states={self.n_states} inputs=[{ins}] outputs=[{outs}]>"

    def copy(self, **changes) -> "StateSpace":
        kw = dict(A=self.A.copy(), B=self.B.copy(), C=self.C.copy(), D=self.D.copy(),
                  inputs=self.inputs, outputs=self.outputs, states=self.states, name=self.name)
        kw.update(changes)
        return StateSpace(kw.pop("A"), kw.pop("B"), kw.pop("C"), kw.pop("D"), **kw)

    # ------------------------------------------------------------- group access
    def _resolve(self, names, side) -> list[str]:
        groups = self.inputs if side == "input" else self.outputs
        if names is None:
            return list(groups)
        if isinstance(names, str):
            names = [names]
        out = []
        for nm in names:
            if nm in groups:
                out.append(nm)
                continue
            fam = self.family(nm, side=side)
            if fam:
                out.extend(fam)
                continue
            raise GroupError(
                f"{'system ' + repr(self.name) + ': ' if self.name else ''}no {side} group {nm!r}; "
                f"{side} groups are {list(groups)}"
            )
        if len(set(out)) != len(out):
            raise GroupError(f"{side} groups {out} name a group twice")
        return out

    def family(self, base: str, side: str = "input") -> list[str]:
        """Members ``base[1], base[2], ...`` of a stacked group family, in order of index."""
        groups = self.inputs if side == "input" else self.outputs
        found = []
        for nm in groups:
            mt = FAMILY_PATTERN.match(nm)
            if mt and mt.group("base") == base:
                found.append((int(mt.group("idx")), nm))
        return [nm for _, nm in sorted(found)]

    def input_index(self, names) -> np.ndarray:
        """Indices into the input vector of the named groups (family names expand)."""
        names = self._resolve(names, "input")
        return np.concatenate([np.arange(*self._in_off[n]) for n in names] or [np.zeros(0, int)]).astype(int)

    def output_index(self, names) -> np.ndarray:
        """Indices into the output vector of the named groups (family names expand)."""
        names = self._resolve(names, "output")
        return np.concatenate([np.arange(*self._out_off[n]) for n in names] or [np.zeros(0, int)]).astype(int)

    def input_slice(self, name: str) -> slice:
        if name not in self._in_off:
            self._resolve(name, "input")  # raises a helpful error for unknown names
            raise GroupError(f"input {name!r} is a family, use input_index")
        return slice(*self._in_off[name])

    def output_slice(self, name: str) -> slice:
        if name not in self._out_off:
            self._resolve(name, "output")
            raise GroupError(f"output {name!r} is a family, use output_index")
        return slice(*self._out_off[name])

    def input_size(self, names) -> int:
        return int(self.input_index(names).size)

    def output_size(self, names) -> int:
        return int(self.output_index(names).size)

    def subsystem(self, outputs=None, inputs=None) -> "StateSpace":
        """The map from the named input groups to the named output groups."""
        out_names = self._resolve(outputs, "output")
        in_names = self._resolve(inputs, "input")
        oi, ii = self.output_index(out_names), self.input_index(in_names)
        return StateSpace(self.A, self.B[:, ii], self.C[oi, :], self.D[np.ix_(oi, ii)],
                          inputs=[(n, self.inputs[n]) for n in in_names],
                          outputs=[(n, self.outputs[n]) for n in out_names],
                          states=self.states, name=self.name)

    def __getitem__(self, key):
        """``G[outputs, inputs]``: subsystem by group names (a name, a list, or ``:``)."""
        if not isinstance(key, tuple) or len(key) != 2:
            raise GroupError("index a StateSpace as G[output_groups, input_groups]")
        outs, ins = key
        outs = None if isinstance(outs, slice) and outs == slice(None) else outs
        ins = None if isinstance(ins, slice) and ins == slice(None) else ins
        return self.subsystem(outs, ins)

    def rename(self, inputs: Mapping[str, str] | None = None, outputs: Mapping[str, str] | None = None,
               name: str | None = None) -> "StateSpace":
        """A copy with groups renamed by the given old -> new maps."""
        inputs, outputs = dict(inputs or {}), dict(outputs or {})
        for old in inputs:
            if old not in self.inputs:
                raise GroupError(f"rename: no input group {old!r}; input groups are {list(self.inputs)}")
        for old in outputs:
            if old not in self.outputs:
                raise GroupError(f"rename: no output group {old!r}; output groups are {list(self.outputs)}")
        return self.copy(inputs=[(inputs.get(k, k), v) for k, v in self.inputs.items()],
                         outputs=[(outputs.get(k, k), v) for k, v in self.outputs.items()],
                         name=self.name if name is None else name)

    def regroup(self, inputs=None, outputs=None) -> "StateSpace":
        """A copy with new group partitions (same total sizes), e.g. to merge a family."""
        return self.copy(inputs=inputs if inputs is not None else self.inputs,
                         outputs=outputs if outputs is not None else self.outputs)

    # --------------------------------------------------------------- analysis
    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.A) if self.n_states else np.zeros(0, complex)

    def is_stable(self, margin: float = 0.0) -> bool:
        """True when every pole has real part < -margin (Hurwitz; :func:`~drake_coop.linear.spectrum.block_eigvals`)."""
        p = block_eigvals(self.A) if self.n_states else np.zeros(0, complex)
        return bool(np.all(p.real < -margin)) if p.size else True

    def evaluate(self, s: complex) -> np.ndarray:
        """Transfer matrix ``C (sI - A)^-1 B + D`` at the complex point s."""
        if self.n_states == 0:
            return self.D.astype(complex)
        n = self.n_states
        return self.C @ np.linalg.solve(s * np.eye(n) - self.A, self.B) + self.D

    def freqresp(self, omega: Iterable[float]) -> np.ndarray:
        """Frequency response at the angular frequencies omega: array (len(omega), ny, nu)."""
        omega = np.atleast_1d(np.asarray(omega, dtype=float))
        if self.n_states == 0:
            return np.repeat(self.D[None].astype(complex), omega.size, axis=0)
        # Hessenberg-free approach: diagonalize when well conditioned, else solve per point
        w, V = np.linalg.eig(self.A)
        if np.linalg.cond(V) < 1e8:
            Bt = np.linalg.solve(V, self.B)
            Ct = self.C @ V
            res = np.einsum("ik,fk,kj->fij", Ct, 1.0 / (1j * omega[:, None] - w[None, :]), Bt)
            return res + self.D[None]
        return np.stack([self.evaluate(1j * wk) for wk in omega])

    def dcgain(self) -> np.ndarray:
        return np.real(self.evaluate(0.0))

    # ---------------------------------------------------------- interconnection
    def lft_lower(self, K, inputs, outputs) -> "StateSpace":
        """Lower LFT F_L(self, K): K's output drives the named ``inputs`` of self, K reads
        self's named ``outputs``. The remaining groups stay external; the states are
        ``[x_self; x_K]``. ``K`` may be a StateSpace or a static matrix.
        """
        return _lft(self, K, inputs, outputs, upper=False)

    def lft_upper(self, Delta, inputs, outputs) -> "StateSpace":
        """Upper LFT F_U(self, Delta): Delta's output drives the named ``inputs`` (e.g. ``d``)
        of self, Delta reads the named ``outputs`` (e.g. ``v``). States are ``[x_Delta; x_self]``.
        """
        return _lft(self, Delta, inputs, outputs, upper=True)

    def __neg__(self):
        return self.copy(C=-self.C, D=-self.D)

    def scale_outputs(self, factor) -> "StateSpace":
        return self.copy(C=np.asarray(factor) * self.C, D=np.asarray(factor) * self.D)

    # ------------------------------------------------------------------ Drake
    def to_drake(self):
        """A pydrake ``LinearSystem`` with the same matrices (the groups are not kept)."""
        from pydrake.systems.primitives import LinearSystem

        return LinearSystem(self.A, self.B, self.C, self.D)

    @classmethod
    def from_drake(cls, system, *, inputs=None, outputs=None, name="") -> "StateSpace":
        """From a pydrake ``LinearSystem`` (or ``AffineSystem``, whose offsets must be zero)."""
        if hasattr(system, "f0"):
            if np.any(np.asarray(system.f0()) != 0) or np.any(np.asarray(system.y0()) != 0):
                raise DimensionError("from_drake: the affine system has nonzero offsets f0/y0")
        if getattr(system, "time_period", lambda: 0.0)() != 0.0:
            raise DimensionError("from_drake: only continuous-time systems are supported")
        return cls(system.A(), system.B(), system.C(), system.D(), inputs=inputs, outputs=outputs,
                   name=name or system.get_name())


def static_gain(K, inputs=None, outputs=None, name="") -> StateSpace:
    """A memoryless system y = K u."""
    K = np.atleast_2d(np.asarray(K, dtype=float))
    return StateSpace(np.zeros((0, 0)), np.zeros((0, K.shape[1])), np.zeros((K.shape[0], 0)), K,
                      inputs=inputs, outputs=outputs, name=name)


def as_system(K, rows: int, cols: int, what: str) -> StateSpace:
    """``K`` itself if it is a StateSpace, else the static gain of the ``rows x cols`` matrix ``K``
    (a scalar for 1 x 1); ``what`` names the caller in the DimensionError of a wrong shape."""
    if isinstance(K, StateSpace):
        return K
    K = np.asarray(K, dtype=float)
    if K.ndim == 0 or K.size == 1 and rows * cols == 1:
        K = K.reshape(1, 1)
    if K.shape != (rows, cols):
        raise DimensionError(f"{what}: static gain must be {rows}x{cols}, got shape {K.shape}")
    return static_gain(K)


def _lft(G: StateSpace, K, inputs, outputs, upper: bool) -> StateSpace:
    what = "lft_upper" if upper else "lft_lower"
    in_names = G._resolve(inputs, "input")
    out_names = G._resolve(outputs, "output")
    ui, yi = G.input_index(in_names), G.output_index(out_names)
    K = as_system(K, ui.size, yi.size, what)
    if K.n_inputs != yi.size or K.n_outputs != ui.size:
        raise DimensionError(
            f"{what}: the loop system maps {K.n_inputs} -> {K.n_outputs} signals, but the "
            f"connected outputs {out_names} have {yi.size} and inputs {in_names} have {ui.size}"
        )
    wi = np.setdiff1d(np.arange(G.n_inputs), ui)
    zi = np.setdiff1d(np.arange(G.n_outputs), yi)
    A, B1, B2 = G.A, G.B[:, wi], G.B[:, ui]
    C1, C2 = G.C[zi, :], G.C[yi, :]
    D11, D12 = G.D[np.ix_(zi, wi)], G.D[np.ix_(zi, ui)]
    D21, D22 = G.D[np.ix_(yi, wi)], G.D[np.ix_(yi, ui)]
    Ak, Bk, Ck, Dk = K.A, K.B, K.C, K.D
    nu = ui.size
    M = np.eye(nu) - Dk @ D22
    if nu and np.linalg.cond(M) > 1e12:
        raise NotWellPosedError(f"{what}: I - D_K D22 is singular; the loop over {in_names}/{out_names} is not well posed")
    Minv = np.linalg.inv(M) if nu else np.zeros((0, 0))
    # u = Minv (Ck xk + Dk C2 x + Dk D21 w);  y = C2 x + D21 w + D22 u
    Ux, Uk, Uw = Minv @ Dk @ C2, Minv @ Ck, Minv @ Dk @ D21
    Yx, Yk, Yw = C2 + D22 @ Ux, D22 @ Uk, D21 + D22 @ Uw
    Axx, Axk, Akx, Akk = A + B2 @ Ux, B2 @ Uk, Bk @ Yx, Ak + Bk @ Yk
    Bx, Bkk, Cx, Ck_ = B1 + B2 @ Uw, Bk @ Yw, C1 + D12 @ Ux, D12 @ Uk
    Dcl = D11 + D12 @ Uw
    parts = [(G, "G"), (K, "K")]
    if upper:  # states [x_K; x_G]
        Acl = np.block([[Akk, Akx], [Axk, Axx]])
        Bcl, Ccl, parts = np.vstack([Bkk, Bx]), np.hstack([Ck_, Cx]), parts[::-1]
    else:
        Acl = np.block([[Axx, Axk], [Akx, Akk]])
        Bcl, Ccl = np.vstack([Bx, Bkk]), np.hstack([Cx, Ck_])
    states = ([x for S, d in parts for x in (S.states or [f"{S.name or d}.x{i}" for i in range(S.n_states)])]
              if (G.states or K.states) else None)
    in_keep = [(n, s) for n, s in G.inputs.items() if n not in in_names]
    out_keep = [(n, s) for n, s in G.outputs.items() if n not in out_names]
    return StateSpace(Acl, Bcl, Ccl, Dcl, inputs=in_keep, outputs=out_keep, states=states, name=G.name)


def append(*systems: StateSpace, index: Sequence[int] | None = None, name: str = "") -> StateSpace:
    """Block-diagonal stack ``diag(G_1, ..., G_N)``.

    Group names that occur in more than one system are made distinct by an index suffix,
    ``"w"`` of the i-th system becoming ``"w[i]"`` (1-based, or from ``index``); names
    unique across the systems are kept as they are. Already indexed names are kept.
    """
    if len(systems) == 1 and isinstance(systems[0], (list, tuple)):
        systems = tuple(systems[0])
    if not systems:
        raise DimensionError("append: no systems given")
    for k, s in enumerate(systems):
        if not isinstance(s, StateSpace):
            raise DimensionError(f"append: item {k} is a {type(s).__name__}, not a StateSpace")
    index = list(index) if index is not None else list(range(1, len(systems) + 1))
    if len(index) != len(systems):
        raise DimensionError(f"append: {len(index)} indices for {len(systems)} systems")

    def names(side):
        count = {}
        for s in systems:
            for g in (s.inputs if side == "input" else s.outputs):
                count[g] = count.get(g, 0) + 1
        out = []
        for k, s in zip(index, systems):
            for g, sz in (s.inputs if side == "input" else s.outputs).items():
                out.append((f"{g}[{k}]" if count[g] > 1 else g, sz))
        seen = [g for g, _ in out]
        if len(set(seen)) != len(seen):
            raise GroupError(f"append: {side} group names clash after indexing: {seen}")
        return out

    A = block_diag(*[s.A for s in systems])
    B = block_diag(*[s.B for s in systems])
    C = block_diag(*[s.C for s in systems])
    D = block_diag(*[s.D for s in systems])
    states = None
    if any(s.states for s in systems):
        states = []
        for k, s in zip(index, systems):
            states += [f"{st}[{k}]" for st in (s.states or [f"x{i}" for i in range(s.n_states)])]
    return StateSpace(A, B, C, D, inputs=names("input"), outputs=names("output"), states=states, name=name)
