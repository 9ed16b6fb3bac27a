"""Simulation: the closed-loop diagram built from the blocks, flown, recorded and measured.

What lives here: the wiring of the detailed closed loop from its parts (:mod:`.wiring`: one
vehicle's loop, then the load, gust, reference and controller around it; the loggers), the
built diagram and its simulation (:mod:`.closed_loop`), the prediction-model loop
(:mod:`.prediction_loop`), one scenario's flight (:mod:`.flight`: reference and controller
built from the scenario, metrics, record), the flight record the plots and replays draw
(:mod:`.record`), the metrics of ``metrics.json`` (:mod:`.metrics`) and the pre-flight
thrust check (:mod:`.feasibility`).

May import: :mod:`slung_drake.scenario`, :mod:`slung_drake.controllers`,
:mod:`slung_drake.systems`, :mod:`slung_drake.view` and every layer below them; never
:mod:`slung_drake.report`, :mod:`slung_drake.sweep` or the CLI.
"""
