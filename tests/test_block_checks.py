"""The block-wise forms of the certificate checks of large loops equal the whole-matrix ones: the
eigenvalues by block-triangular form, the Popov tests of the combined multiplier per group of
atoms sharing channels, and the LMI matrix assembled by sparse products."""

import dataclasses

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from drake_coop.iqc import ConstantDelay, NormBound, Sector, SlowlyVarying, Uncertainty, ZamesFalb
from drake_coop.iqc import core
from drake_coop.iqc.certificate import (channel_components, combined_blocks_definite, combined_multiplier,
                                        popov_positive)
from drake_coop.iqc.core import extended_system, lmi_matrix
from drake_coop.iqc.uncertainty import StackedUncertainty
from drake_coop.linear import StateSpace
from drake_coop.linear.spectrum import block_eigvals, triangular_blocks


def _block_triangular(rng, sizes, repeat_first=0, coupling=1.0):
    """A random block lower-triangular matrix with diagonal blocks of ``sizes`` (the first block
    repeated ``repeat_first`` more times with the same entries), its states shuffled; returns it
    and the diagonal blocks."""
    blocks = [rng.standard_normal((n, n)) for n in sizes]
    blocks = [blocks[0]] * repeat_first + blocks
    n = sum(b.shape[0] for b in blocks)
    M = np.zeros((n, n))
    off = 0
    for b in blocks:
        k = b.shape[0]
        M[off:off + k, off:off + k] = b
        M[off:off + k, :off] = coupling * rng.standard_normal((k, off)) * (rng.random((k, off)) < 0.3)
        off += k
    p = rng.permutation(n)
    return M[np.ix_(p, p)], blocks


def _matched_distance(a, b) -> float:
    """The largest distance between the multisets ``a`` and ``b`` under their best pairing."""
    cost = np.abs(a[:, None] - b[None, :])
    r, c = linear_sum_assignment(cost)
    return float(cost[r, c].max())


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_block_eigvals_are_the_eigenvalues_of_the_diagonal_blocks(seed):
    """Against the blocks the matrix was built from, its states shuffled (a repeated block has
    eigenvalues of high multiplicity, and with strong coupling the matrix is far from normal: its
    whole eigendecomposition is then off by up to 0.4 here), and against the whole matrix's
    eigenvalues where those are well conditioned (distinct blocks, weak coupling)."""
    rng = np.random.default_rng(seed)
    M, blocks = _block_triangular(rng, [3, 5, 1, 4, 2] * 14, repeat_first=6)
    assert M.shape[0] >= 64
    assert len(triangular_blocks(M)) == len(blocks)
    ref = np.concatenate([np.linalg.eigvals(b) for b in blocks])
    ours = block_eigvals(M)
    assert ours.size == ref.size and _matched_distance(ours, ref) <= 1e-10 * max(1.0, np.abs(ref).max())
    M2, _ = _block_triangular(rng, [3, 5, 1, 4, 2] * 14, coupling=1e-3)
    ref2 = np.linalg.eigvals(M2)
    assert _matched_distance(block_eigvals(M2), ref2) <= 1e-8 * max(1.0, np.abs(ref2).max())


def test_block_eigvals_of_an_irreducible_matrix_and_small_ones():
    rng = np.random.default_rng(3)
    M = rng.standard_normal((80, 80))  # one strongly connected component
    assert len(triangular_blocks(M)) == 1
    assert np.allclose(np.sort_complex(block_eigvals(M)), np.sort_complex(np.linalg.eigvals(M)))
    S = np.array([[-1.0, 0.0], [5.0, -3.0]])
    assert sorted(block_eigvals(S).real) == [-3.0, -1.0]  # below BLOCK_MIN_STATES: decomposed whole
    assert block_eigvals(np.zeros((0, 0))).size == 0
    with pytest.raises(ValueError, match="square"):
        block_eigvals(np.zeros((2, 3)))


def test_is_stable_through_blocks_sees_one_unstable_block():
    rng = np.random.default_rng(4)
    M, _ = _block_triangular(rng, [4] * 20)
    M -= (np.max(np.linalg.eigvals(M).real) + 0.1) * np.eye(M.shape[0])
    G = StateSpace(M, np.ones((M.shape[0], 1)), np.ones((1, M.shape[0])), np.zeros((1, 1)))
    assert G.is_stable()
    blocks = triangular_blocks(M)
    i = blocks[7][0]
    M2 = M.copy()
    M2[i, i] += 5.0  # one block's eigenvalues move right
    assert bool(np.all(np.linalg.eigvals(M2).real < 0)) is G.copy(A=M2).is_stable()


def _team_system(rng, n_agents=4, states=3):
    """A stable plant with one scalar uncertainty channel per agent (d_i -> v_i) and w -> z."""
    n = n_agents * states
    A = rng.standard_normal((n, n)) * 0.3
    A -= (np.max(np.linalg.eigvals(A).real) + 1.0) * np.eye(n)
    B = rng.standard_normal((n, n_agents + 1))
    C = rng.standard_normal((n_agents + 1, n))
    D = 0.1 * rng.standard_normal((n_agents + 1, n_agents + 1))
    return StateSpace(A, B, C, D, inputs={"d": n_agents, "w": 1}, outputs={"v": n_agents, "z": 1})


def _whole_matrix_test(ext, lam):
    A, B, C, D, P, n_v = combined_multiplier(ext, lam)
    return popov_positive(A, B[:, :n_v], C, D[:, :n_v], P), popov_positive(A, B[:, n_v:], C, D[:, n_v:], -P)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_popov_per_channel_group_equals_the_whole_combined_multiplier(seed):
    """Agents 1 and 3 carry the same multipliers (identical blocks, tested once), agent 2 a sector that
    needs a large norm-bound weight, agent 4 a delay; the weights are drawn so that some draws fail
    on one agent's block only."""
    rng = np.random.default_rng(seed)
    M = _team_system(rng)
    same = Uncertainty(("d", "v"), [NormBound(), ZamesFalb()])
    unc = StackedUncertainty([(same, 1, 1), (Uncertainty(("d", "v"), [NormBound(), Sector(0.5, 1.5)]), 1, 1),
                              (same, 1, 1), (Uncertainty(("d", "v"), [NormBound(), ConstantDelay(0.3),
                                                                       SlowlyVarying(1.0)]), 1, 1)])
    ext = extended_system(M, unc, ("w", "z"))
    groups = channel_components([at.v_index for at in ext.atoms], 4)
    assert groups is not None and len(groups) == 4
    seen = set()
    for _ in range(12):
        lam = rng.uniform(0.2, 3.0, size=len(ext.atoms))
        ours = combined_blocks_definite(ext, lam)
        assert ours == _whole_matrix_test(ext, lam)
        seen.add(ours)
    assert (True, True) in seen and any(not a for a, _ in seen)  # both outcomes met


def test_a_channel_without_atoms_is_not_definite():
    """One norm bound on the second of two channels only: the first channel's blocks are zero, which
    the group-wise test refuses as the whole-matrix one does."""
    rng = np.random.default_rng(5)
    M = _team_system(rng, n_agents=2)
    ext = extended_system(M, Uncertainty(("d", "v"), [NormBound()]), ("w", "z"))
    assert len(ext.atoms) == 2  # one norm bound per channel
    assert combined_blocks_definite(ext, [1.0, 1.0]) == (True, True)
    ext.atoms = [ext.atoms[1]]
    assert channel_components([at.v_index for at in ext.atoms], 2) is None
    assert combined_blocks_definite(ext, [1.0]) == _whole_matrix_test(ext, [1.0]) == (False, False)


def test_lmi_matrix_by_sparse_products_equals_the_dense_assembly(monkeypatch):
    rng = np.random.default_rng(6)
    M = _team_system(rng, n_agents=5, states=4)
    unc = Uncertainty(("d", "v"), [NormBound(), ConstantDelay(0.2)])
    ext = extended_system(M, StackedUncertainty([(unc, 1, 1)] * 5), ("w", "z"))
    n = ext.n_states
    X = rng.standard_normal((n, n))
    X = X + X.T
    lam = rng.uniform(0.1, 2.0, size=len(ext.atoms))
    monkeypatch.setattr(core, "SPARSE_MIN_STATES", 10**9)
    dense = lmi_matrix(ext, X, lam, 2.5)
    monkeypatch.setattr(core, "SPARSE_MIN_STATES", 1)
    sparse = lmi_matrix(ext, X, lam, 2.5)
    # the reference: term by term, as the LMI is written
    A, B, C, D = ext.A, ext.B, ext.C, ext.D
    ref = np.block([[A.T @ X + X @ A, X @ B], [B.T @ X, np.zeros((B.shape[1], B.shape[1]))]])
    for lk, sl, at in zip(lam, ext.rows, ext.atoms):
        CD = np.hstack([C[sl], D[sl]])
        ref += lk * CD.T @ at.P @ CD
    CDz = np.hstack([C[-ext.n_z:], D[-ext.n_z:]])
    ref += CDz.T @ CDz
    ref[n + ext.n_d:, n + ext.n_d:] -= 2.5 * np.eye(ext.n_w)
    ref = 0.5 * (ref + ref.T)
    scale = np.abs(ref).max()
    assert np.abs(dense - ref).max() <= 1e-12 * scale
    assert np.abs(sparse - ref).max() <= 1e-12 * scale
