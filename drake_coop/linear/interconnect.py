"""Interconnections of :class:`~drake_coop.linear.StateSpace` systems, by group name.

:func:`series` and :func:`feedback` compose whole systems; :func:`connect` closes static loops
from named outputs to named inputs (a block diagram of appended systems, :func:`append`);
:func:`junction` is a static block given by named terms (summing points, gains, pass-throughs)
and :func:`merge_groups` selects groups and concatenates them into new ones. The LFTs are the
methods :meth:`StateSpace.lft_lower` / :meth:`StateSpace.lft_upper`.

A block diagram by name: ``e = r - y`` around a plant ``P`` (``u -> y``) and a controller ``K``
(``e -> u``), the measurement passed out as ``y_out``:

>>> P = StateSpace([[-1.0]], [[1.0]], [[1.0]], inputs={"u": 1}, outputs={"y": 1})
>>> K = static_gain([[2.0]], inputs={"e": 1}, outputs={"u": 1})
>>> J = junction({"e": {"r": 1.0, "y_in": -1.0}, "y_out": {"y_in": 1.0}}, {"r": 1, "y_in": 1})
>>> loop = connect(append(P, K, J), [("y", "y_in"), ("u", "u"), ("e", "e")])
>>> dict(loop.inputs), dict(loop.outputs), loop.A.tolist()
({'r': 1}, {'y_out': 1}, [[-3.0]])
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from drake_coop.errors import DimensionError, GroupError, NotWellPosedError
from drake_coop.linear.statespace import StateSpace, append, as_system, static_gain

__all__ = ["series", "feedback", "append", "connect", "junction", "merge_groups"]


def series(first: StateSpace, second: StateSpace) -> StateSpace:
    """``second * first``: every output of ``first`` feeds the inputs of ``second`` in order.
    The result has ``first``'s input groups and ``second``'s output groups; states ``[x1; x2]``.
    """
    if first.n_outputs != second.n_inputs:
        raise DimensionError(
            f"series: {first.name or 'first'} has {first.n_outputs} outputs, "
            f"{second.name or 'second'} has {second.n_inputs} inputs"
        )
    A = np.block([[first.A, np.zeros((first.n_states, second.n_states))],
                  [second.B @ first.C, second.A]])
    B = np.vstack([first.B, second.B @ first.D])
    C = np.hstack([second.D @ first.C, second.C])
    D = second.D @ first.D
    return StateSpace(A, B, C, D, inputs=first.inputs, outputs=second.outputs,
                      name=second.name or first.name)


def feedback(G: StateSpace, K, sign: float = -1.0) -> StateSpace:
    """Closed loop of ``u = r + sign * K y`` around G (negative feedback by default).
    The result maps G's input groups (now the reference r) to G's output groups.
    """
    K = as_system(K, G.n_inputs, G.n_outputs, "feedback")
    if K.n_inputs != G.n_outputs or K.n_outputs != G.n_inputs:
        raise DimensionError(f"feedback: K must map {G.n_outputs} -> {G.n_inputs}, got {K.n_inputs} -> {K.n_outputs}")
    M = np.eye(G.n_inputs) - sign * K.D @ G.D
    if G.n_inputs and np.linalg.cond(M) > 1e12:
        raise NotWellPosedError("feedback: I - sign*D_K D_G is singular")
    Mi = np.linalg.inv(M)
    # u = Mi (r + sign*(K.C xk + K.D C x))
    Ux, Uk, Ur = sign * Mi @ K.D @ G.C, sign * Mi @ K.C, Mi
    Yx, Yk, Yr = G.C + G.D @ Ux, G.D @ Uk, G.D @ Ur
    A = np.block([[G.A + G.B @ Ux, G.B @ Uk], [K.B @ Yx, K.A + K.B @ Yk]])
    B = np.vstack([G.B @ Ur, K.B @ Yr])
    C = np.hstack([Yx, Yk])
    return StateSpace(A, B, C, Yr, inputs=G.inputs, outputs=G.outputs, name=G.name)


def connect(G: StateSpace, pairs: Sequence[tuple[str, str]], gains: Mapping | None = None) -> StateSpace:
    """Close static loops by name: each ``(output_group, input_group)`` pair feeds that output
    into that input (``u_in = gain * y_out``, gain identity unless given in ``gains`` keyed by
    the pair). The connected input groups disappear; the connected outputs too.

    Example: ``connect(S, [("z[1]", "w[2]"), ("z[2]", "w[1]")])``.
    """
    pairs = list(pairs)
    gains = dict(gains or {})
    out_names = [o for o, _ in pairs]
    in_names = [i for _, i in pairs]
    if len(set(in_names)) != len(in_names):
        raise GroupError(f"connect: an input group is driven twice in {pairs}")
    uniq_out = list(dict.fromkeys(out_names))
    yi_sizes = {o: G.output_size(o) for o in uniq_out}
    ui_sizes = {i: G.input_size(i) for i in in_names}
    K = np.zeros((sum(ui_sizes.values()), sum(yi_sizes.values())))
    row = 0
    col_off = {}
    c = 0
    for o in uniq_out:
        col_off[o] = c
        c += yi_sizes[o]
    for o, i in pairs:
        g = np.asarray(gains.get((o, i), np.eye(ui_sizes[i], yi_sizes[o])), dtype=float)
        if g.ndim == 0:
            g = g * np.eye(ui_sizes[i], yi_sizes[o])
        if g.shape != (ui_sizes[i], yi_sizes[o]):
            raise DimensionError(f"connect: gain for {(o, i)} must be {ui_sizes[i]}x{yi_sizes[o]}, got {g.shape}")
        K[row:row + ui_sizes[i], col_off[o]:col_off[o] + yi_sizes[o]] = g
        row += ui_sizes[i]
    return G.lft_lower(K, inputs=in_names, outputs=uniq_out)


def junction(outputs: Mapping[str, Mapping[str, object]], inputs: Mapping[str, int], *, name: str = "") -> StateSpace:
    """A static block by named terms: output group ``o`` is ``sum_i g_oi u_i`` over the input groups
    ``i`` of ``outputs[o]``.

    Parameters
    ----------
    outputs : mapping of str to (mapping of str to gain)
        Output groups in order; for each, the input groups it reads and their gains. A scalar gain is
        that multiple of the identity (the output has the input's size); a matrix gain is
        ``size(o) x size(i)``. Every term of one output must give it the same size.
    inputs : mapping of str to int
        Input groups (in order) and their sizes; a group no output reads is allowed.
    name : str, optional

    Raises
    ------
    GroupError
        A term names an input group not in ``inputs``, or an output has no terms.
    DimensionError
        Gains of an output that disagree on its size.

    Examples
    --------
    >>> S = junction({"t": {"r0": 0.75, "w": 1.0}, "v": {"w": 0.1}}, {"r0": 1, "w": 1})
    >>> S.D, dict(S.outputs)
    (array([[0.75, 1.  ],
           [0.  , 0.1 ]]), {'t': 1, 'v': 1})
    """
    inputs = {str(k): int(v) for k, v in inputs.items()}
    off, k = {}, 0
    for g, size in inputs.items():
        off[g], k = (k, k + size), k + size
    rows, groups = [], []
    for o, terms in outputs.items():
        if not terms:
            raise GroupError(f"junction {name!r}: output {o!r} has no terms")
        blocks, size = {}, None
        for i, gain in terms.items():
            if i not in inputs:
                raise GroupError(f"junction {name!r}: output {o!r} reads {i!r}, which is not among the input groups "
                                 f"{list(inputs)}")
            g = np.asarray(gain, dtype=float)
            g = g * np.eye(inputs[i]) if g.ndim == 0 else np.atleast_2d(g)
            if g.shape[1] != inputs[i] or (size is not None and g.shape[0] != size):
                raise DimensionError(f"junction {name!r}: the gain of {i!r} in {o!r} has shape {g.shape}; expected "
                                     f"({size if size is not None else 'any'}, {inputs[i]})")
            size, blocks[i] = g.shape[0], g
        row = np.zeros((size, k))
        for i, g in blocks.items():
            row[:, off[i][0]:off[i][1]] = g
        rows.append(row)
        groups.append((o, size))
    return static_gain(np.vstack(rows) if rows else np.zeros((0, k)), inputs=list(inputs.items()), outputs=groups,
                       name=name)


def _listed(spec, groups) -> dict:
    if spec is None:
        return {g: [g] for g in groups}
    return {new: [old] if isinstance(old, str) else list(old) for new, old in spec.items()}


def merge_groups(G: StateSpace, outputs: Mapping[str, Sequence[str]] | None = None,
                 inputs: Mapping[str, Sequence[str]] | None = None, name: str | None = None) -> StateSpace:
    """The subsystem of the listed groups, concatenated into new groups in the order given.

    ``outputs={"v": ["v_s", "v_tau"], "z": "alpha"}`` gives the output groups ``v`` (``v_s`` then
    ``v_tau``) and ``z`` (``alpha`` renamed), and drops the other outputs; a family name expands
    (``"d"`` for ``d[1], d[2], ...``). None keeps that side's groups as they are.

    Examples
    --------
    >>> G = StateSpace([[-1.0]], [[1.0, 2.0]], [[1.0], [3.0]], inputs={"a": 1, "b": 1}, outputs={"p": 1, "q": 1})
    >>> M = merge_groups(G, outputs={"pq": ["q", "p"]}, inputs={"u": ["b", "a"]})
    >>> dict(M.outputs), M.C.ravel().tolist(), M.B.ravel().tolist()
    ({'pq': 2}, [3.0, 1.0], [2.0, 1.0])
    """
    outs, ins = _listed(outputs, G.outputs), _listed(inputs, G.inputs)
    sub = G.subsystem(outputs=[g for gs in outs.values() for g in gs], inputs=[g for gs in ins.values() for g in gs])
    return sub.regroup(inputs=[(new, sub.input_size(gs)) for new, gs in ins.items()],
                       outputs=[(new, sub.output_size(gs)) for new, gs in outs.items()]).copy(
        name=G.name if name is None else name)
