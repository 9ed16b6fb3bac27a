"""Reporting: what a person reads and looks at after flights, and the commands that make it.

What lives here: a scenario's outputs (:mod:`.outputs`: ``run_scenario``'s table,
``metrics.json``, signals CSV, plots, replay), the figures (:mod:`.plots`), the HTML replays
(:mod:`.replay`), the diagram figure (:mod:`.diagram_figure`), the attitude-loop analysis
document (:mod:`.loop_analysis`), the comparison with the paper (:mod:`.compare`), the LQR
demonstration on the prediction model (:mod:`.lqr_demo`) and the regeneration of the
generated documents (:mod:`.docs`, ``make docs``).

May import: :mod:`slung_drake.simulation` and every layer below it; never
:mod:`slung_drake.sweep` or the CLI.
"""
