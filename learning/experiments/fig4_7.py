"""Fig. 4.7: SSD true-positive rates at the split (the seed's 117) with 4 atoms, linear QTD on the lidar vs tabular
QTD on the vertex (the oracle-state baseline), the SSD target policy, each with the step size fig4_4 picked; box
plots of twenty samples of five trials drawn without replacement (4.3.3). Also the reduced-stochasticity variant
(4.3.3: the crosswalk on the branch's lane only). Rows count only trials whose split atoms converged
(ch4_drive.py)."""

from __future__ import annotations

from .ch4_drive import tpr_figure


def main(argv: list[str] | None = None):
    return tpr_figure("fig4_7", 4, argv, __doc__, reduced=True)


if __name__ == "__main__":
    main()
