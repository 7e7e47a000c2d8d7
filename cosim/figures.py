"""The figures of the rig configuration: ``pendulab config check``'s derived values, as a table."""
from __future__ import annotations

from matplotlib.figure import Figure

__all__ = ["plot_config_check"]


def plot_config_check(check, fig=None) -> Figure:
    """The rows of a :class:`pendulab.cosim.config_check.ConfigCheck` (key, value, unit, source) as a
    table, its conflicts counted in the title; a new figure, or ``fig``."""
    def val(v):
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(f"{x:.4g}" for x in v) + "]"
        return f"{v:.5g}"

    fig = fig or Figure(figsize=(10.0, 0.3 * len(check.rows) + 1.0))
    ax = fig.subplots()
    ax.axis("off")
    cells = [[r["key"], val(r["value"]), r["unit"], r["source"][:70]] for r in check.rows]
    table = ax.table(cellText=cells, colLabels=["key", "value", "unit", "source"], loc="center", cellLoc="left")
    table.auto_set_font_size(False)
    table.set_fontsize(7)
    ax.set_title(f"{check.source}: {len(check.rows)} derived values, {len(check.conflicts)} conflicts", fontsize=9)
    return fig
