"""drake_coop: robust synthesis for cooperative systems, on Drake.

The library, from the bottom up (each layer imports only the ones above it in this list):

``errors``
    one exception hierarchy (DimensionError, OptionError, StabilityError, InfeasibleError, ...).
``linear``
    StateSpace with named signal groups, interconnections, norms, grid LPV, balancing and
    reduction, plain-data (JSON) forms.
``graphs``
    weighted directed graphs, topologies, parametric adjacency matrices.
``network``
    cooperative systems: stacked agents, the lumped model F_L(S, A kron I), extended agents,
    uncertainty on edges.
``lmi``
    the only code that builds SDPs and QPs: problems over MathematicalProgram, backends
    (clarabel, OSQP workspace, Drake's solvers), certificates, bisection, sequential LMIs.
``iqc``
    IQC multipliers, J-spectral factorization, lumped, distributed and compositional robust
    performance analysis.
``synthesis``
    H-inf output feedback, grid LPV, the robust IQC loop, cooperative synthesis.
``edges``
    edge-weight synthesis (chapters 3 and 4).
``mpc``
    task-prioritized LMPC / NMPC docking (chapter 5).
``biped``
    ASLB walking trajectory optimization (chapter 6).
``plants``
    agent models: F-16 VISTA, chapter-3 / chapter-4 agents, quadrotor, rover, ASLB.
``systems``
    Drake LeafSystems and Diagram factories (agents, interconnections, IQC monitors,
    MultibodyPlant scenes).
``parallel``
    one executor interface: inline, process pool, dask.distributed.
``report``
    results folders: JSON, figures, HTML, Meshcat recordings.

On top: ``scenario`` (YAML -> frozen dataclasses), ``studies`` (every study of the
dissertation, with its scenario dataclasses, runners and figures) and ``cli`` (the
``drake-coop`` command).
"""

__version__ = "0.1.0"
__all__ = ["__version__"]
