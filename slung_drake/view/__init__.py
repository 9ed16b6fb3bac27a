"""The Meshcat view: the vehicle, cable and load drawn in Drake's Meshcat, live or recorded.

What lives here: the scene and its frames (:mod:`.scene`: the paper's z-down frame placed in
Meshcat's z-up world, the quad, cable, load, reference and predicted paths, the camera) and
the live view wired into a diagram (:mod:`.live`: a publisher ``LeafSystem`` and
``add_live_view``). Recorded replays are :mod:`slung_drake.report.replay`'s.

May import: :mod:`slung_drake.control` (the reference type), :mod:`slung_drake.physics` and
the layers below; never :mod:`slung_drake.systems` (an independent sibling) nor anything
above.
"""
