"""Planning through clutter (docs/planning.md): free space as boxes around the obstacles
inflated for the whole vehicle, a route by Graph of Convex Sets (Marcucci et al., Science
Robotics 2023), a smooth bounded trajectory of the load by a convex program over the route,
checked on samples; :class:`~slung_drake.control.planning.reference.PlanReference` flies it.
"""
