"""Numbers from results: metrics, comparisons on one mode path, campaign statistics, the
paper's claims. Writes no file and draws no figure (that is :mod:`mjftc.report`)."""
