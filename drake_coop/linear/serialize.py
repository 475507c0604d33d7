"""Plain-data (JSON) forms of StateSpace and GridLPV systems, for checkpoints and results.

The forms hold the matrices as nested lists, the signal groups in order, the state names and the
system name; a GridLPV holds its parameters (values and rate bounds) and the system at every grid
point. No pickle: the data is plain JSON, and reading it back checks it like any other input.

Examples
--------
>>> from drake_coop.linear import StateSpace
>>> G = StateSpace([[-1.0]], [[1.0]], [[2.0]], inputs={"u": 1}, outputs={"y": 1}, name="G")
>>> H = system_from_dict(system_to_dict(G))
>>> (H.A, H.C, dict(H.inputs), H.name)
(array([[-1.]]), array([[2.]]), {'u': 1}, 'G')
"""

from __future__ import annotations

import math

import numpy as np

from drake_coop.errors import DimensionError
from drake_coop.linear.lpv import GridLPV, Parameter
from drake_coop.linear.statespace import StateSpace

__all__ = ["system_to_dict", "system_from_dict"]


def _ss_to_dict(G: StateSpace) -> dict:
    return {"A": G.A.tolist(), "B": G.B.tolist(), "C": G.C.tolist(), "D": G.D.tolist(),
            "inputs": [[k, int(v)] for k, v in G.inputs.items()],
            "outputs": [[k, int(v)] for k, v in G.outputs.items()],
            "states": list(G.states) if G.states else None, "name": G.name}


def system_to_dict(system) -> dict:
    """A StateSpace or GridLPV as plain data (:func:`system_from_dict` reads it back)."""
    if isinstance(system, GridLPV):
        return {"grid": [{"name": p.name, "values": [float(v) for v in p.values],
                          "rate": p.rate if math.isfinite(p.rate) else None} for p in system.parameters],
                "points": [[[float(x) for x in pt], _ss_to_dict(system.grid_system(*pt))] for pt in system.points]}
    if isinstance(system, StateSpace):
        return _ss_to_dict(system)
    raise DimensionError(f"system_to_dict: expected a StateSpace or GridLPV, got {type(system).__name__}")


def _ss_from_dict(d) -> StateSpace:
    try:
        mats = [np.array(d[k], dtype=float) for k in "ABCD"]
        groups = {k: [(str(g), int(n)) for g, n in d[k]] for k in ("inputs", "outputs")}
    except (KeyError, TypeError, ValueError) as exc:
        raise DimensionError(f"system_from_dict: not a state-space record ({exc})") from None
    n = mats[0].shape[0] if mats[0].ndim == 2 else 0
    shapes = [(n, n), (n, sum(s for _, s in groups["inputs"])), (sum(s for _, s in groups["outputs"]), n)]
    mats = [M.reshape(shape) if M.size == 0 else M for M, shape in zip(mats[:3], shapes)] + [mats[3]]
    if mats[3].size == 0:
        mats[3] = mats[3].reshape(shapes[2][0], shapes[1][1])
    return StateSpace(*mats, inputs=groups["inputs"], outputs=groups["outputs"], states=d.get("states"),
                      name=d.get("name") or "")


def system_from_dict(data):
    """The StateSpace or GridLPV of :func:`system_to_dict`'s plain data.

    Raises
    ------
    DimensionError
        The data is not such a record, or its matrices do not fit together.
    """
    if isinstance(data, dict) and "grid" in data:
        try:
            params = []
            for p in data["grid"]:
                if isinstance(p, dict):
                    rate = p.get("rate")
                    params.append(Parameter(str(p["name"]), tuple(float(v) for v in p["values"]),
                                            math.inf if rate is None else float(rate)))
                else:  # [name, values]
                    params.append(Parameter(str(p[0]), tuple(float(v) for v in p[1])))
            points = {tuple(float(x) for x in pt): _ss_from_dict(ss) for pt, ss in data["points"]}
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise DimensionError(f"system_from_dict: not a grid LPV record ({exc})") from None
        return GridLPV(params, points)
    if isinstance(data, dict):
        return _ss_from_dict(data)
    raise DimensionError(f"system_from_dict: expected a mapping, got {type(data).__name__}")
