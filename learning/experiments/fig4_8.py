"""Fig. 4.8: SSD true-positive rates at the split with 32 atoms, linear vs tabular QTD (as fig4_7), and both
learners' evaluation steps (4.3.3: "both representations are learning a useful policy that achieves the minimum
number of time steps"). Rows count only trials whose split atoms converged (ch4_drive.py)."""

from __future__ import annotations

from .ch4_drive import tpr_figure


def main(argv: list[str] | None = None):
    return tpr_figure("fig4_8", 32, argv, __doc__, reduced=False)


if __name__ == "__main__":
    main()
