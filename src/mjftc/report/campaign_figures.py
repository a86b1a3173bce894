"""The figures of a Monte Carlo campaign, from its ``summary.json`` and store.

``figures/attitude_bands.png``, ``error_bands.png``, ``ise_histogram.png`` and
``mode_occupancy.png``; each drawn on its own :class:`~matplotlib.figure.Figure` (no pyplot,
no backend switch). :func:`run_campaign_with_figures` is the campaign as ``mjftc montecarlo``
runs it: the store and summary (:func:`mjftc.campaign.runner.run_campaign`), then these.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..analysis.statistics import BANDS_MIN_RUNS, Z95
from ..campaign import storage as st
from ..campaign.runner import run_campaign, store_maker
from ..campaign.summary import beside_bands
from ..io import atomic_write_bytes

__all__ = ["write_figures", "run_campaign_with_figures"]


def run_campaign_with_figures(scenario, out: Path, *,
                              progress: Callable[[int, int], None] | None = None,
                              **kw) -> dict:
    """:func:`~mjftc.campaign.runner.run_campaign` (same arguments), then
    :func:`write_figures`. A second process (:mod:`.painter`) makes the store, imports
    matplotlib while the chunks run, and draws all four figures: the two that need no
    percentile band while the summary computes the bands
    (:func:`mjftc.campaign.summary.beside_bands`), the two that need them once they are
    in (the first two in a process it forks then, beside the other two: :func:`_painted`);
    this process imports neither zarr nor matplotlib (a process's first figure costs
    0.5-0.9 CPU-s of imports, fonts and text layout, paid once instead of twice:
    docs/PERFORMANCE.md). A third process imports zarr and makes a new campaign's store
    while the chunk threads load the kernel, then ends. Where there is no painter (or it
    is gone) the figures are drawn here, with matplotlib loaded while the chunks run
    (:func:`_preload`), and the store is made here where its process is missing. All are
    written after summary.json; the figures are the same bytes whoever draws them."""
    from . import painter as painting

    calls = []
    # forked now, while this process has one thread (the chunk threads start later): the
    # painter imports matplotlib while the chunks run and draws the figures at the end;
    # the store's process imports zarr and makes a new campaign's store
    # (runner.store_maker). The painter never touches zarr (whose threads would make a
    # fork of it unsafe) and is forked first, so that it holds no end of the other's pipes
    painter = painting.start()
    storer = _started(painting.start(), _import_zarr)

    def make_store(out_, lay, attrs, h, seed):
        try:
            job = storer.submit(st.create_store, out_, lay, attrs, h, seed)
        except OSError:  # the process is gone: made here (runner.store_maker)
            return None

        def wait():
            try:
                return storer.result(job, _PAINTER_TIMEOUT)
            except (EOFError, TimeoutError, BrokenPipeError, ConnectionError):
                # the process is gone: the store it made, or one made here
                if (Path(out_) / st.LEDGER_NAME).is_file():
                    return st.open_ledger(out_)
                return st.create_store(out_, lay, attrs, h, seed)
            finally:
                storer.close()  # its work is done (closing again later is a no-op)

        return wait

    def cb(done, total):
        # the first call: arguments, store and executor are ready, no chunk has run; the
        # second: a chunk is committed, the kernel runs on the chunk threads. matplotlib is
        # imported then, not beside the chunk threads' loading of the kernel: Python both,
        # they would take turns while the second core waits (the painter imports it on the
        # first call)
        calls.append(done)
        if len(calls) == 1 and painter is not None:
            try:
                painter.submit(_preload_plotting)
            except OSError:  # the painter is gone: the figures are drawn here
                pass
        if len(calls) == 2:
            # the bands' kernel, and matplotlib only if this process will draw
            threading.Thread(target=_preload, args=(total, painter is None),
                             name="mjftc-preload", daemon=True).start()
        if progress is not None:
            progress(done, total)

    early: dict[str, bytes] = {}
    unbanded: list[int] = []  # the painter's job that starts the two without a band
    band_jobs: list[int] = []  # its job of the band figures, sent as the bands are in
    banded: list[tuple] = []  # what the band figures need, when it was not sent then
    talk = threading.Lock()  # one thread at a time sends to the painter

    def beside(summary):
        # the two figures that need no percentile band, drawn while the bands are computed
        # on two threads (they release the GIL): by a child of the painter, else here;
        # written after summary.json
        if painter is not None:
            try:
                with talk:
                    unbanded.append(painter.submit(_start_unbanded_figures, str(out),
                                                   _unbanded_part(summary)))
                return
            except OSError:  # the painter is gone: drawn here
                pass
        try:
            early.update(_draw_unbanded_figures(out, summary))
        except Exception:  # noqa: BLE001 - write_figures draws them again and reports it
            early.clear()

    def then(summary):
        # called on the summary's band thread as soon as the bands are in: the band
        # figures' job is sent now if the first job went before it (its result is small,
        # so the painter is never blocked sending a result nobody reads while this send
        # waits for it to read: each figure job's message and result are larger than a
        # pipe holds), else once the summary is written (_painted)
        if painter is None:
            return
        part = ({k: summary[k] for k in ("e2_t", "bands", "exact_second_moment",
                                         "runs_completed")}, _campaign_system(Path(out)))
        with talk:
            if unbanded:
                try:
                    band_jobs.append(painter.submit(_band_figures_and_the_others, *part))
                except OSError:  # the painter is gone: drawn here
                    pass
            else:
                banded.append(part)

    try:
        with beside_bands(beside, then), (store_maker(make_store) if storer is not None
                                          else contextlib.nullcontext()):
            summary = run_campaign(scenario, out, progress=cb, **kw)
        if painter is not None:
            _painted(painter, unbanded, band_jobs, banded, early)
    finally:
        for p in (painter, storer):
            if p is not None:
                p.close()
    try:
        _write_figures(out, summary, early)
    except OSError as exc:
        from ..errors import StorageError

        raise StorageError(f"out={out}: {exc.strerror or exc} while drawing the figures; the "
                           f"campaign's {summary['runs_completed']} runs and summary.json are "
                           "committed; free space and run it again with resume=True to draw "
                           "them") from None
    return summary


def _started(p, first):
    """Painter ``p`` (None if it could not be forked) with its first job ``first`` sent;
    None if it is gone already."""
    if p is None:
        return None
    try:
        p.submit(first)
        return p
    except OSError:  # gone already: its work is done here
        p.close()
        return None


#: in the painter: the result of the figures without a band, drawn by its child process
_UNBANDED: list = []


def _start_unbanded_figures(out, summary: dict) -> None:
    """In the painter: :func:`_draw_unbanded_figures` in a process forked from it, beside
    the band figures it draws next (:func:`_band_figures_and_the_others`)."""
    from .painter import in_child

    _UNBANDED.append(in_child(_draw_unbanded_figures, out, summary))


def _band_figures_and_the_others(summary: dict, plant) -> dict[str, bytes]:
    """In the painter: the attitude bands, the error bands by another child beside it, and
    the two figures without a band from the first child (any figure a child did not
    deliver is left out: drawn by the campaign's process instead)."""
    from .painter import in_child

    t = np.asarray(summary["e2_t"]["t"])
    n = summary["runs_completed"]
    waits = [in_child(lambda: {"error_bands.png": _png(_error_bands(t, summary, n))})]
    figs: dict[str, bytes] = {}
    try:
        figs["attitude_bands.png"] = _png(_attitude_bands(t, summary["bands"], n, plant))
    finally:  # the children's figures read (and they reaped) whatever became of these
        waits += _UNBANDED
        _UNBANDED.clear()
        for wait in waits:
            try:
                figs.update(wait())
            except Exception:  # noqa: BLE001 - write_figures draws them, reports any error
                pass
    return figs


def _painted(painter, unbanded: list[int], band_jobs: list[int], banded: list[tuple],
             drawn: dict) -> None:
    """The painter's figures into ``drawn``: the job that starts the two without a band
    read back (at once: a child of the painter draws them), then the band figures' job
    (sent already, or sent now) read back with all four; nothing is sent once a job
    failed. A figure the painter does not deliver (gone, failed, too slow) is left out:
    :func:`_write_figures` draws it here."""
    try:
        for job in unbanded + band_jobs:
            drawn.update(painter.result(job, _PAINTER_TIMEOUT) or {})
        for part in banded:
            drawn.update(painter.result(painter.submit(_band_figures_and_the_others, *part),
                                        _PAINTER_TIMEOUT))
    except Exception:  # noqa: BLE001 - drawn here instead (and any error reported)
        # and nothing more sent: a painter that timed out may be blocked sending
        pass


#: how long the painter's results are waited for before they are made here instead (s)
_PAINTER_TIMEOUT = 60.0


def _import_zarr() -> None:
    """In the painter, before it makes a store: zarr's import (about 0.3 s)."""
    import zarr  # noqa: F401


def _unbanded_part(summary: dict) -> dict:
    """What :func:`_draw_unbanded_figures` reads of the summary (sent to the painter)."""
    return {k: summary[k] for k in ("e2_t", "occupancy", "runs_completed", "ise_e")}


def _draw_unbanded_figures(out, summary: dict) -> dict[str, bytes]:
    """The PNGs of the histogram of int ||e||^2 dt and the mode occupancy (no band)."""
    t = np.asarray(summary["e2_t"]["t"])
    return {"ise_histogram.png": _png(_ise_histogram(Path(out), summary)),
            "mode_occupancy.png": _png(_mode_occupancy(t, summary["occupancy"],
                                                       summary["runs_completed"]))}


def _preload(runs: int, plotting: bool = True) -> None:
    """What the end of a campaign of ``runs`` runs needs, loaded while its chunks run: the
    compiled kernel of the percentile bands when they will use it (a cache load, about
    0.05 s, or its first compile, about 9 s: docs/PERFORMANCE.md), then matplotlib if
    this process draws figures (``plotting``)."""
    if runs >= BANDS_MIN_RUNS:
        try:
            from ..analysis.order_stats import preload

            preload()
        except Exception:  # noqa: BLE001 - the summary's own call compiles it or reports it
            pass
    if plotting:
        _preload_plotting()


def _preload_plotting() -> None:
    """Import matplotlib while the chunks run (the kernel leaves the GIL free), and draw
    a small figure of the kinds the campaign draws (lines, a band, log and symlog axes,
    a legend, text, PNG): a process's first figure pays for its fonts, text layout and
    PNG encoder once (the painter's two band figures took 0.9 s instead of 0.5 s without
    it, measured), then the figures at the end do not."""
    try:
        import matplotlib.backends.backend_agg  # noqa: F401 - what savefig(png) renders with
        from matplotlib.figure import Figure

        fig = Figure(figsize=(2, 2))
        ax1, ax2 = fig.subplots(2, 1)
        t = np.linspace(0.0, 1.0, 11)
        ax1.fill_between(t, t, 2 * t, alpha=0.3, label="band")
        ax1.plot(t, 1.5 * t, lw=1.2, label="median")
        ax1.set_yscale("symlog", linthresh=1e-3)
        ax1.legend(fontsize=8)
        ax1.set_title("t")
        ax2.plot(t, 1.0 + t, "k--")
        ax2.set_yscale("log")
        ax2.set_xlabel("time [s]")
        fig.suptitle("warm")
        _png(fig)
    except Exception:  # pragma: no cover - write_figures reports any real problem
        pass


def _campaign_system(out: Path):
    """(scenario, system) of the campaign in ``out`` (from its store), for names and units;
    None if the store does not say."""
    import tomllib

    from ..scenario.assemble import build_system
    from ..scenario.schema import scenario_from_dict

    try:
        attrs = st.read_attrs(out / st.STORE_NAME)
        sc = scenario_from_dict(tomllib.loads(attrs["scenario_toml"]), "campaign scenario")
        return sc, build_system(sc)
    except Exception:  # figures with generic labels rather than none
        return None


def write_figures(out: Path, summary: dict) -> list[Path]:
    """Percentile bands, the histogram of int ||e||^2 dt, mode occupancy (PNG); axes named
    and in the units of the campaign's system (the scenario recorded in its store)."""
    return _write_figures(out, summary, {})


def _write_figures(out: Path, summary: dict, drawn: dict[str, bytes]) -> list[Path]:
    """:func:`write_figures`, the figures in ``drawn`` (name -> PNG) already drawn."""
    out = Path(out)
    fig_dir = out / "figures"
    fig_dir.mkdir(exist_ok=True)
    t = np.asarray(summary["e2_t"]["t"])
    n = summary["runs_completed"]
    figs = {"attitude_bands.png": lambda: _attitude_bands(t, summary["bands"], n,
                                                          _campaign_system(out)),
            "error_bands.png": lambda: _error_bands(t, summary, n),
            "ise_histogram.png": lambda: _ise_histogram(out, summary),
            "mode_occupancy.png": lambda: _mode_occupancy(t, summary["occupancy"], n)}
    paths = []
    for name, draw in figs.items():
        png = drawn[name] if name in drawn else _png(draw())
        # derived from the store, like summary.json: atomic, no fsync
        atomic_write_bytes(fig_dir / name, png, durable=False)
        paths.append(fig_dir / name)
    return paths


def _png(fig) -> bytes:
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return buf.getvalue()


def _attitude_bands(t: np.ndarray, B: dict, n: int, plant=None):
    from matplotlib.figure import Figure

    from .labels import is_paper_plant, label

    axes = [k[len("attitude."):] for k in B if k.startswith("attitude.")]
    paper, units = True, {}
    if plant is not None:
        sc, sysm = plant
        paper = is_paper_plant(sc)
        units = dict(zip(sysm.state_names, sysm.state_units, strict=True))
    # fixed margins rather than layout="constrained": its layout passes were 40 % of the
    # figures' time (cProfile), 0.45 s of a campaign (measured)
    hgt = 2.2 * len(axes) + 0.8
    fig = Figure(figsize=(7, hgt))
    axs = fig.subplots(len(axes), 1, sharex=True, squeeze=False)
    fig.subplots_adjust(left=0.12, right=0.97, top=1 - 0.5 / hgt, bottom=0.5 / hgt,
                        hspace=0.12)
    for ax, a in zip(axs[:, 0], axes, strict=True):
        b = np.asarray(B[f"attitude.{a}"], float)
        ax.fill_between(t, b[:, 0], b[:, 2], alpha=0.3, label="5-95 %")
        ax.plot(t, b[:, 1], lw=1.2, label="median")
        ax.set_ylabel(label(a, units.get(a, "rad")))
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axs[-1, 0].set_xlabel("time [s]")
    what = "Attitude" if paper else f"x1 states ({', '.join(axes)})"
    fig.suptitle(f"{what} over {n} runs: 5-50-95 % percentile bands")
    return fig


def _error_bands(t: np.ndarray, summary: dict, n: int):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 6))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    fig.subplots_adjust(left=0.13, right=0.97, top=0.89, bottom=0.08, hspace=0.22)
    b = np.asarray(summary["bands"]["error_norm"], float)
    ax1.fill_between(t, b[:, 0], b[:, 2], alpha=0.3, label="5-95 %")
    ax1.plot(t, b[:, 1], lw=1.2, label="median")
    ax1.set_yscale("symlog", linthresh=1e-3)
    ax1.set_ylabel("||e|| [state units]")
    ax1.set_title("estimation error ||[x - xhat; g - ghat]||")
    ax1.grid(alpha=0.3)
    ax1.legend(fontsize=8)
    e2 = summary["e2_t"]
    m = np.asarray(e2["mean"], float)
    ax2.fill_between(t, np.asarray(e2["ci95_low"], float), np.asarray(e2["ci95_high"], float),
                     alpha=0.3, label="95 % CI of the mean")
    ax2.plot(t, m, lw=1.2, label="Monte Carlo mean")
    exm = summary["exact_second_moment"]
    if exm.get("available"):
        ax2.plot(t, exm["exact_mean"], "k--", lw=1, label="exact (moment equations)")
    ax2.set_yscale("log")
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("E||e||^2 [state units^2]")
    ax2.set_title("mean square estimation error")
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=8)
    fig.suptitle(f"Estimation error over {n} runs")
    return fig


def _ise_histogram(out: Path, summary: dict):
    from matplotlib.figure import Figure

    led = st.open_ledger(out)
    # the committed runs in run order, read chunk file by chunk file (storage.ChunkFiles)
    ise = st.ChunkFiles(out, led.layout, mode="r")["ise_e"]
    vals = []
    for c in sorted(led.completed):
        lo, hi = led.layout.bounds(c)
        vals.append(np.asarray(ise[lo:hi]))
    v = np.concatenate(vals) if vals else np.zeros(0)
    v = v[np.isfinite(v)]
    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    fig.subplots_adjust(left=0.1, right=0.97, top=0.91, bottom=0.13)
    if v.size:
        ax.hist(v, bins=min(60, max(10, int(np.sqrt(v.size)))), alpha=0.8, label=f"{v.size} runs")
        ie = summary["ise_e"]
        ax.axvline(ie["mean"], color="k", lw=1.2, label=f"mean {ie['mean']:.4g}")
        ax.axvspan(*ie["ci95"], color="k", alpha=0.15, label="95 % CI of the mean")
    ax.set_xlabel("int_0^T ||e||^2 dt [state units^2 s]")
    ax.set_ylabel("runs")
    ax.set_title("Integrated squared estimation error (stochastic stability, Def. 1)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def _mode_occupancy(t: np.ndarray, oc: dict, n: int):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4))
    ax1, ax2 = fig.subplots(1, 2)
    fig.subplots_adjust(left=0.06, right=0.99, top=0.84, bottom=0.13, wspace=0.22)
    modes = np.asarray(oc["modes"])
    w = 0.27
    ax1.bar(modes - w, oc["time_fraction_mean"], w, label="Monte Carlo (mean)",
            yerr=Z95 * np.asarray(oc["time_fraction_se"], float), capsize=3)
    ax1.bar(modes, oc["expected_time_fraction"], w, label="transient mean (expm)")
    ax1.bar(modes + w, oc["stationary"], w, label="stationary")
    ax1.set_xticks(modes)
    ax1.set_xlabel("mode")
    ax1.set_ylabel("fraction of time [-]")
    ax1.set_title("Time in each mode")
    ax1.legend(fontsize=8)
    ax1.grid(alpha=0.3, axis="y")
    ft = np.asarray(oc["fraction_at_t"], float)
    pe = np.asarray(oc["expected_at_t"], float)
    for i, md in enumerate(modes):
        line, = ax2.plot(t, ft[:, i], lw=1, label=f"mode {md} (runs)")
        ax2.plot(t, pe[:, i], "--", color=line.get_color(), lw=1)
        ax2.axhline(oc["stationary"][i], color=line.get_color(), lw=0.6, ls=":")
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("P(r(t) = i) [-]")
    ax2.set_title("Mode distribution: runs (solid), p0 expm(Pi t) (dashed), stationary (dotted)",
                  fontsize=9)
    ax2.legend(fontsize=7, ncol=2)
    ax2.grid(alpha=0.3)
    fig.suptitle(f"Mode occupancy over {n} runs")
    return fig
