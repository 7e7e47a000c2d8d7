"""Figures from result objects: each plot function takes a result and returns its figure.

Nothing here opens a window (the Agg backend). The core's results delegate their ``.plot()`` here.
"""
