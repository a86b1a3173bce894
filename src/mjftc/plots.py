"""Figures from results (matplotlib, Agg). Never runs a simulation.

Each figure function takes a list of ``(label, SimResult, run)`` so one run and an overlay of
variants (comparisons) share one code path. Titles carry the paper's figure number.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .io import atomic_write_bytes  # noqa: E402

__all__ = ["fig_modes", "fig_estimates", "fig_states", "plot_run", "save"]

Series = list[tuple[str, object, int]]


def save(fig, path: Path) -> Path:
    """Save atomically as PNG and close the figure."""
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    atomic_write_bytes(Path(path), buf.getvalue())
    return Path(path)


def fig_modes(series: Series, title="Fig. 5: system mode r(t)"):
    """Mode path as a step plot (modes 1..N)."""
    fig, ax = plt.subplots(figsize=(7, 2.8), layout="constrained")
    label, res, q = series[0]
    N = res.problem.system.n_modes
    ax.step(res.t, res.mode[q] + 1, where="post", color="C0", label=f"r(t), {label}")
    ax.set_yticks(range(1, N + 1))
    ax.set_ylim(0.5, N + 0.5)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("mode r(t) [-]")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right")
    return fig


def fig_estimates(series: Series, title="Fig. 6: faults/disturbance g and estimates ĝ"):
    """g (true) and ĝ of every series, one panel per channel."""
    res0 = series[0][1]
    r = res0.g.shape[2]
    fig, axes = plt.subplots(r, 1, figsize=(7, 2.3 * r), sharex=True, squeeze=False,
                             layout="constrained")
    for c in range(r):
        ax = axes[c, 0]
        ax.plot(res0.t, res0.g[series[0][2], :, c], "k-", lw=2.0, label=f"g{c + 1} (true)")
        for j, (label, res, q) in enumerate(series):
            ax.plot(res.t, res.ghat[q, :, c], "--", color=f"C{j}", lw=1.3,
                    label=f"ĝ{c + 1}, {label}")
        ax.set_ylabel(f"g{c + 1} [N m]")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[-1, 0].set_xlabel("time t [s]")
    axes[0, 0].set_title(title)
    return fig


def fig_states(series: Series, which: str, title: str):
    """States of the first (``which="x1"``) or second (``"x2"``) half, one panel each."""
    res0 = series[0][1]
    sysm = res0.problem.system
    k = res0.problem.second_order.k
    idx = range(k) if which == "x1" else range(k, 2 * k)
    fig, axes = plt.subplots(k, 1, figsize=(7, 2.2 * k), sharex=True, squeeze=False,
                             layout="constrained")
    for a, i in enumerate(idx):
        ax = axes[a, 0]
        for j, (label, res, q) in enumerate(series):
            ax.plot(res.t, res.x[q, :, i], color=f"C{j}", lw=1.4, label=label)
        unit = sysm.state_units[i] or "-"
        ax.set_ylabel(f"{sysm.state_names[i]} [{unit}]")
        ax.axhline(0.0, color="0.5", lw=0.6)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[-1, 0].set_xlabel("time t [s]")
    axes[0, 0].set_title(title)
    return fig


def plot_run(res, outdir, run: int = 0, label: str | None = None) -> list[Path]:
    """The figures of one run: Figs. 5-8 of the paper."""
    outdir = Path(outdir)
    sc = res.problem.scenario
    label = label or f"{sc.observer.law.upper()} + {sc.controller.law.upper()}"
    s = [(label, res, run)]
    return [
        save(fig_modes(s), outdir / "fig5_modes.png"),
        save(fig_estimates(s), outdir / "fig6_fault_estimates.png"),
        save(fig_states(s, "x1", "Fig. 7: attitude angles"), outdir / "fig7_attitude.png"),
        save(fig_states(s, "x2", "Fig. 8: angular rates"), outdir / "fig8_rates.png"),
    ]
