"""Every file and figure mjftc writes: run directories, comparison tables, campaign figures,
the reproduction of the paper. Figures are drawn on their own ``matplotlib.figure.Figure``
objects; nothing here switches matplotlib's backend or imports pyplot."""
