"""What a drawn figure shows, read from its matplotlib objects: legend entries, the boxes
of artists on the canvas, the map axes."""

from matplotlib.axes import Axes


def legend_texts(fig) -> list[str]:
    """Every legend entry of the figure (its own legends and its axes')."""
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    for sub in getattr(fig, "subfigs", []):
        legends += list(sub.legends)
    return [t.get_text() for legend in legends for t in legend.get_texts()]


def window_extent(artist, fig):
    """The artist's box in display pixels once the figure is drawn."""
    fig.canvas.draw()
    return artist.get_window_extent(fig.canvas.get_renderer())


def maps(fig):
    """The axes that are not colour bars or secondary axes."""
    return [ax for ax in fig.axes if ax.get_label() != "<colorbar>" and type(ax) is Axes]
