"""`murk reproduce <figure>`: one file per reproduced figure; each writes <figure>.png and <figure>.csv and prints
a claim table (the dissertation's claim | ours | holds?). `--quick` runs in under 10 s (tests use it), and every run
is seeded. The trials run on the sweep engine (sweep/, docs/sweeps.md): `--workers N` processes or `--ray` a Ray
cluster, each finished trial cached so that a stopped sweep resumes."""

FIGURES = ("fig5_2", "fig5_3", "fig5_5", "fig5_6", "fig5_6_optimism", "fig6_3", "fig6_4", "fig6_5", "fig6_6",
           "fig3_3", "fig3_4", "fig3_5", "fig3_6", "fig3_7", "fig8_1", "fig8_3", "fig4_4", "fig4_5", "fig4_7", "fig4_8")
