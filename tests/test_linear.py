"""drake_coop.linear: groups, interconnections, norms, grid LPV."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.optimize import minimize_scalar

from drake_coop.errors import DimensionError, EnvelopeError, GroupError, NotWellPosedError
from drake_coop.linear import (GridLPV, Parameter, StateSpace, append, connect, feedback, h2_norm,
                               hinf_norm, hinf_peak, junction, merge_groups, series, sigma_max, static_gain,
                               transfer_function)


def random_stable(rng, n, m, p, feedthrough=True, name=""):
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.05 + rng.random()) * np.eye(n)
    D = rng.standard_normal((p, m)) if feedthrough else np.zeros((p, m))
    return StateSpace(A, rng.standard_normal((n, m)), rng.standard_normal((p, n)), D, name=name)


def sweep_norm(G):
    """Independent reference: dense log sweep, then local refinement around the best points."""
    w = np.concatenate([[0.0], np.logspace(-4, 4, 8000)])
    s = sigma_max(G, w)
    best = float(max(s.max(), np.linalg.norm(G.D, 2)))
    for k in np.argsort(s)[-5:]:
        if w[k] == 0:
            continue
        lo, hi = np.log(w[max(k - 1, 1)]), np.log(w[min(k + 1, w.size - 1)])
        r = minimize_scalar(lambda t: -sigma_max(G, [np.exp(t)])[0], bounds=(lo, hi), method="bounded",
                            options={"xatol": 1e-13})
        best = max(best, -r.fun)
    return best


def same_response(G1, G2, tol=1e-9):
    w = np.array([0.0, 0.1, 0.7, 2.0, 13.0])
    return np.allclose(G1.freqresp(w), G2.freqresp(w), atol=tol, rtol=tol)


# --------------------------------------------------------------- norms
@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 10), m=st.integers(1, 3), p=st.integers(1, 3),
       ft=st.booleans())
def test_hinf_norm_matches_refined_sweep(seed, n, m, p, ft):
    G = random_stable(np.random.default_rng(seed), n, m, p, feedthrough=ft)
    h = hinf_peak(G)
    ref = sweep_norm(G)
    assert h.value == pytest.approx(ref, rel=1e-6)
    # the returned value is attained at the reported frequency
    at = np.linalg.norm(G.D, 2) if math.isinf(h.frequency) else sigma_max(G, [h.frequency])[0]
    assert at == pytest.approx(h.value, rel=1e-9)
    assert h.upper >= h.value


def test_hinf_norm_lightly_damped_peak():
    # resonance with damping 1e-3: a plain sweep misses the peak, the Hamiltonian method does not
    wn, z = 10.0, 1e-3
    G = StateSpace([[0, 1], [-wn**2, -2 * z * wn]], [[0], [wn**2]], [[1, 0]])
    h = hinf_peak(G)
    assert h.value == pytest.approx(1 / (2 * z * math.sqrt(1 - z**2)), rel=1e-8)
    assert h.frequency == pytest.approx(wn * math.sqrt(1 - 2 * z**2), rel=1e-6)


def test_hinf_norm_unstable_is_inf_and_static():
    assert hinf_norm(StateSpace([[1.0]], [[1.0]], [[1.0]])) == math.inf
    assert hinf_norm(static_gain([[3.0, 4.0]])) == pytest.approx(5.0)


def test_h2_norm_first_order():
    # ||1/(s+a)||_2 = 1/sqrt(2a)
    assert h2_norm(StateSpace([[-2.0]], [[1.0]], [[1.0]])) == pytest.approx(0.5)
    assert h2_norm(StateSpace([[-2.0]], [[1.0]], [[1.0]], [[1.0]])) == math.inf


# --------------------------------------------------------------- groups
def test_groups_and_indexing():
    G = StateSpace(-np.eye(2), np.ones((2, 3)), np.ones((3, 2)), np.arange(9.0).reshape(3, 3),
                   inputs={"w1": 1, "w": 2}, outputs={"z1": 2, "z": 1})
    assert list(G.inputs) == ["w1", "w"] and G.input_slice("w") == slice(1, 3)
    sub = G["z", "w"]
    assert sub.D.tolist() == [[7.0, 8.0]] and list(sub.inputs) == ["w"] and list(sub.outputs) == ["z"]
    with pytest.raises(GroupError, match="no input group 'd'"):
        G["z", "d"]
    with pytest.raises(DimensionError, match="add up to 2 signals"):
        StateSpace(-np.eye(2), np.ones((2, 3)), np.ones((3, 2)), inputs={"a": 1, "b": 1})
    with pytest.raises(DimensionError, match="B must have 2 rows"):
        StateSpace(-np.eye(2), np.ones((3, 1)), np.ones((1, 2)))
    default = StateSpace([[-1.0]], [[1.0]], [[1.0]])
    assert list(default.inputs) == ["u"] and list(default.outputs) == ["y"]


def test_append_keeps_groups_distinct_and_family():
    rng = np.random.default_rng(0)
    a = random_stable(rng, 2, 2, 2).regroup(inputs={"w1": 1, "w": 1}, outputs={"z1": 1, "z": 1})
    b = random_stable(rng, 1, 2, 2).regroup(inputs={"w1": 1, "w": 1}, outputs={"z1": 1, "z": 1})
    S = append(a, b)
    assert list(S.inputs) == ["w1[1]", "w[1]", "w1[2]", "w[2]"]
    assert S.family("w") == ["w[1]", "w[2]"]
    assert S.input_index("w").tolist() == [1, 3]
    assert same_response(S["z[2]", "w1[2]"], b["z", "w1"])
    assert np.allclose(S["z[1]", "w1[2]"].freqresp([0.3]), 0.0)


# ----------------------------------------------------------- LFT identities
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_feedback_equals_lft_with_identity_blocks(seed):
    rng = np.random.default_rng(seed)
    G = random_stable(rng, 3, 2, 2, feedthrough=False)
    K = random_stable(rng, 2, 2, 2)
    cl = feedback(G, K)
    # P = [[G, G], [-G, -G]]-style augmentation: inputs (r, u), outputs (y, -y) ; u = K(-y)
    P = StateSpace(G.A, np.hstack([G.B, G.B]), np.vstack([G.C, G.C]), np.zeros((4, 4)),
                   inputs={"r": 2, "u": 2}, outputs={"y": 2, "m": 2})
    lft = P.lft_lower(-K, inputs="u", outputs="m")
    assert same_response(cl, lft)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_lft_series_and_append_associativity(seed):
    rng = np.random.default_rng(seed)
    G = random_stable(rng, 3, 3, 3).regroup(inputs={"w": 1, "u": 2}, outputs={"z": 1, "y": 2})
    K1 = random_stable(rng, 2, 2, 2) .scale_outputs(0.2)
    K2 = random_stable(rng, 1, 2, 2).scale_outputs(0.2)
    # lft with a series connection equals nested lft
    KK = series(K1, K2)
    direct = G.lft_lower(KK, inputs="u", outputs="y")
    # nested: put K1 into an augmented plant first
    Gaug = append(G.rename(inputs={"u": "u"}), K2.rename(inputs={"u": "k2in"}, outputs={"y": "k2out"}))
    # close u <- K2 output, K2 input <- K1(y)
    step1 = connect(Gaug, [("k2out", "u")])
    nested = step1.lft_lower(K1, inputs="k2in", outputs="y")
    assert same_response(direct, nested, tol=1e-8)
    # append then lft on one block equals lft then append
    H = random_stable(rng, 2, 1, 1).rename(inputs={"u": "v"}, outputs={"y": "q"})
    left = append(G, H).lft_lower(K1, inputs="u", outputs="y")
    right = append(G.lft_lower(K1, inputs="u", outputs="y"), H)
    assert same_response(left, right, tol=1e-8)
    assert list(left.inputs) == list(right.inputs) == ["w", "v"]


def test_lft_upper_matches_lower_up_to_state_order():
    rng = np.random.default_rng(3)
    G = random_stable(rng, 3, 2, 2).regroup(inputs={"d": 1, "w": 1}, outputs={"v": 1, "z": 1})
    Delta = random_stable(rng, 1, 1, 1).scale_outputs(0.3)
    up = G.lft_upper(Delta, inputs="d", outputs="v")
    lo = G.lft_lower(Delta, inputs="d", outputs="v")
    assert same_response(up, lo)
    perm = np.r_[3, 0, 1, 2]  # upper LFT orders the states [x_Delta; x_G]
    assert np.allclose(up.A, lo.A[np.ix_(perm, perm)]) and np.allclose(up.B, lo.B[perm])


def test_lft_errors():
    G = StateSpace(-np.eye(1), [[1.0, 1.0]], [[1.0], [1.0]], [[0, 1.0], [0, 1.0]],
                   inputs={"w": 1, "u": 1}, outputs={"z": 1, "y": 1})
    with pytest.raises(DimensionError, match="static gain must be 1x1"):
        G.lft_lower(np.eye(2), inputs="u", outputs="y")
    with pytest.raises(NotWellPosedError):
        G.lft_lower(np.eye(1), inputs="u", outputs="y")  # 1 - D22 K = 0
    with pytest.raises(GroupError):
        G.lft_lower(np.eye(1), inputs="q", outputs="y")


def test_connect_by_names_equals_matrix_lft():
    rng = np.random.default_rng(5)
    S = append(*[random_stable(rng, 2, 2, 2).regroup(inputs={"w1": 1, "w": 1}, outputs={"z1": 1, "z": 1})
                 for _ in range(3)])
    A = np.array([[0, 0.4, 0.6], [0.3, 0, 0], [0, 0.5, 0]])
    H1 = S.lft_lower(A, inputs="w", outputs="z")  # family names expand to w[1..3], z[1..3]
    Kfull = S.lft_lower(A, inputs=[f"w[{i}]" for i in (1, 2, 3)], outputs=[f"z[{i}]" for i in (1, 2, 3)])
    assert same_response(H1, Kfull)
    # a directed cycle closed by name equals the matrix LFT with the cycle's adjacency
    pairs = [("z[1]", "w[2]"), ("z[2]", "w[3]"), ("z[3]", "w[1]")]
    gains = {pr: 0.5 for pr in pairs}
    cyc = connect(S, pairs, gains=gains)
    Acyc = np.array([[0, 0, 0.5], [0.5, 0, 0], [0, 0.5, 0]])
    assert same_response(cyc, S.lft_lower(Acyc, inputs="w", outputs="z"))
    assert "w[1]" not in cyc.inputs and "z[2]" not in cyc.outputs


def test_junction_block_diagram_equals_feedback():
    """A loop drawn by names (plant, controller, summing junction) equals feedback() of the same blocks."""
    rng = np.random.default_rng(11)
    P = random_stable(rng, 3, 1, 1).regroup(inputs={"u": 1}, outputs={"y": 1})
    K = random_stable(rng, 2, 1, 1, feedthrough=False).regroup(inputs={"e": 1}, outputs={"u": 1})
    J = junction({"e": {"r": 1.0, "y_in": -1.0}, "y_out": {"y_in": 1.0}}, {"r": 1, "y_in": 1})
    loop = connect(append(P, K, J), [("y", "y_in"), ("u", "u"), ("e", "e")])
    ref = series(K, P)  # r -> e = r - y -> K -> P -> y, closed by unit negative feedback
    assert same_response(loop, feedback(ref.regroup(inputs={"r": 1}, outputs={"y_out": 1}), np.eye(1)))
    # matrix gains and sizes; unknown inputs, empty outputs and disagreeing sizes are refused
    M = junction({"a": {"x": [[1.0, 2.0]], "y": 3.0}}, {"x": 2, "y": 1})
    assert M.D.tolist() == [[1.0, 2.0, 3.0]] and dict(M.outputs) == {"a": 1}
    with pytest.raises(GroupError, match="'q'"):
        junction({"a": {"q": 1.0}}, {"x": 1})
    with pytest.raises(GroupError, match="no terms"):
        junction({"a": {}}, {"x": 1})
    with pytest.raises(DimensionError, match="shape"):
        junction({"a": {"x": 1.0, "y": np.ones((2, 2))}}, {"x": 1, "y": 2})


def test_merge_groups_selects_and_concatenates():
    rng = np.random.default_rng(12)
    G = random_stable(rng, 2, 3, 3).regroup(inputs={"a": 1, "b": 1, "c": 1}, outputs={"p": 1, "q": 1, "r": 1})
    M = merge_groups(G, outputs={"rq": ["r", "q"]}, inputs={"ca": ["c", "a"]})
    assert dict(M.inputs) == {"ca": 2} and dict(M.outputs) == {"rq": 2}
    assert np.array_equal(M.D, G.D[np.ix_([2, 1], [2, 0])]) and np.array_equal(M.A, G.A)
    S = append(G, G)                       # families expand: "a" is a[1], a[2]
    F = merge_groups(S, inputs={"a": "a"}, outputs=None)
    assert dict(F.inputs) == {"a": 2} and list(F.outputs) == list(S.outputs)
    with pytest.raises(GroupError):
        merge_groups(G, inputs={"x": ["nope"]})


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(0, 4), proper=st.booleans())
def test_transfer_function_matches_polynomials(seed, n, proper):
    rng = np.random.default_rng(seed)
    den = np.concatenate([[rng.uniform(0.5, 2.0)], rng.standard_normal(n)])
    num = rng.standard_normal(n + 1 if proper else max(n, 1))
    G = transfer_function(num, den)
    s = 1j * np.array([0.1, 1.0, 7.0]) + 0.3
    assert G.n_states == n
    assert np.allclose([G.evaluate(x)[0, 0] for x in s], np.polyval(num, s) / np.polyval(den, s), rtol=1e-9)
    with pytest.raises(DimensionError, match="improper"):
        transfer_function(np.ones(n + 2), den)
    with pytest.raises(DimensionError, match="den"):
        transfer_function([1.0], [0.0, 1.0])


def test_drake_roundtrip():
    rng = np.random.default_rng(7)
    G = random_stable(rng, 3, 2, 1)
    back = StateSpace.from_drake(G.to_drake(), inputs={"a": 1, "b": 1})
    assert np.allclose(back.A, G.A) and np.allclose(back.D, G.D) and list(back.inputs) == ["a", "b"]


# ---------------------------------------------------------------- grid LPV
def test_grid_lpv_interpolation_and_envelope():
    lpv = GridLPV([Parameter("h", (0.0, 1.0), rate=0.5), Parameter("M", (0.0, 2.0))],
                  lambda h, M: StateSpace([[-1.0 - h - M]], [[1.0]], [[1.0 + h * M]]))
    assert len(lpv) == 4 and lpv.rates() == {"h": 0.5, "M": math.inf}
    mid = lpv.at(h=0.5, M=1.0)
    assert mid.A[0, 0] == pytest.approx(-2.5)
    assert mid.C[0, 0] == pytest.approx(1.0 + 0.25 * 2.0)  # bilinear interpolation of h*M over corners
    assert lpv.grid_system(1.0, 2.0).C[0, 0] == pytest.approx(3.0)
    with pytest.raises(EnvelopeError, match="outside the grid"):
        lpv.at(h=1.5, M=0.0)
    with pytest.raises(DimensionError, match="strictly increasing"):
        GridLPV([Parameter("h", (1.0, 0.0))], lambda h: StateSpace([[-1.0]], [[1.0]], [[1.0]]))
