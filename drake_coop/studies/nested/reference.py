"""The dissertation's Table 2.4 (cooperative nested synthesis): rows, graphs and published numbers."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Optional

__all__ = ["PaperResult", "Table24Row", "TABLE_2_4", "table_row"]


@dataclass(frozen=True)
class PaperResult:
    """One method's published numbers in a row of Table 2.4.

    Attributes
    ----------
    time_s : float
        Elapsed time of the synthesis in MATLAB [s].
    gamma_nom, gamma_rob : float
        Published robust performance levels of K_nom and K_rob.
    x_size : int
        Size of the storage matrix X.
    """

    time_s: float
    gamma_nom: float
    gamma_rob: float
    x_size: int

    def as_dict(self) -> dict:
        return {"time_s": self.time_s, "gamma_nom": self.gamma_nom, "gamma_rob": self.gamma_rob,
                "x_size": self.x_size}


@dataclass(frozen=True)
class Table24Row:
    """A row of Table 2.4.

    Attributes
    ----------
    row : int
        Row number (1-12 the dissertation's; 13, 14 added here: DP with N = 20, 50).
    graph : {"DP", "DG", "DC"}
        Directed path, directed graph (N = 3 only) or directed cycle.
    n_agents : int
        Number of vehicles N.
    lumped, distributed : PaperResult or None
        The published numbers of each method (None where the dissertation has none).
    """

    row: int
    graph: Literal["DP", "DG", "DC"]
    n_agents: int
    lumped: Optional[PaperResult]
    distributed: Optional[PaperResult]

    def paper(self, method: str) -> Optional[PaperResult]:
        """The published numbers of ``method`` (``"lumped"`` or ``"distributed"``), or None."""
        return self.lumped if method == "lumped" else self.distributed if method == "distributed" else None


#: Table 2.4 of the dissertation. Rows 2-12 give one set of numbers, in the distributed columns
#: (2.4.3 quotes rows 2 and 6 as distributed results).
TABLE_2_4 = (
    Table24Row(1, "DP", 2, PaperResult(542.94, 5.23, 4.56, 68), PaperResult(203.79, 5.61, 4.91, 24)),
    Table24Row(2, "DP", 3, None, PaperResult(287.16, 5.41, 5.03, 24)),
    Table24Row(3, "DG", 3, None, PaperResult(362.99, 5.64, 5.23, 24)),
    Table24Row(4, "DG", 3, PaperResult(3360.0, 5.76, 5.17, 102), PaperResult(306.55, 5.59, 5.22, 24)),
    Table24Row(5, "DC", 3, None, PaperResult(331.16, 5.60, 5.35, 24)),
    Table24Row(6, "DP", 4, None, PaperResult(450.30, 5.62, 4.91, 24)),
    Table24Row(7, "DC", 4, None, PaperResult(454.87, 5.62, 5.14, 24)),
    Table24Row(8, "DP", 5, None, PaperResult(558.54, 5.62, 5.15, 24)),
    Table24Row(9, "DC", 5, None, PaperResult(555.07, 5.62, 5.15, 24)),
    Table24Row(10, "DP", 6, None, PaperResult(1412.59, 5.62, 5.14, 24)),
    Table24Row(11, "DC", 6, None, PaperResult(1424.58, 5.62, 5.14, 24)),
    Table24Row(12, "DP", 10, None, PaperResult(922.3607, 5.62, 5.14, 24)),
    Table24Row(13, "DP", 20, None, None),
    Table24Row(14, "DP", 50, None, None),
)


def table_row(row: int) -> Table24Row:
    """The row ``row`` of :data:`TABLE_2_4` (a KeyError-like ValueError naming the known rows)."""
    for spec in TABLE_2_4:
        if spec.row == row:
            return spec
    raise ValueError(f"Table 2.4 has no row {row}; rows are {[r.row for r in TABLE_2_4]}")
