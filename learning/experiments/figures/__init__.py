"""The figures whose trial shares its module with `murk reproduce`'s entry point (fig3_3, fig5_2, fig5_3, fig5_5):
each module here is that figure's sweep, claim table, CSV and drawing; learning/experiments/FIG.py keeps the
protocol (its docstring, the figure's --help), the trial and what the trial needs.

The trial cache keys a trial by the code hash of its module and every `learning` module it imports
(sweep/codehash.py). The hash does not enter this package (it is one of codehash.ENGINE_MODULES), so a title, a
label or a claim's wording changes here without moving the trials to a new cache folder. Nothing a trial runs may
live here: the cache would not see an edit to it.
"""
