"""Campaign storage: one zarr group ``DIR/campaign.zarr`` plus an atomic JSON ledger.

Layout (readable with one ``xarray.open_zarr(DIR / "campaign.zarr")``):

- per run (dim ``run``): ``metrics`` (run, metric), every numeric leaf of
  :func:`mjftc.analysis.metrics.run_metrics`, the coordinate ``metric`` naming each by its path
  (``ds.metrics.sel(metric="tracking_error.rms")``, ``states.phi.settling_time``,
  ``fault_estimation_error.rms_per_channel.1``, ...; ``None`` -> NaN), ``diverged``,
  ``switches``, ``time_in_mode`` (run, mode) in s, ``ise_e`` = int_0^T ||e||^2 dt;
- decimated trajectories (dims ``run, time[, axis]``): ``state_error_norm`` ||x - xhat||,
  ``fault_error_norm`` ||g - ghat||, ``attitude`` x1, ``mode_t`` (0-based mode, -1 after a
  divergence);
- attributes: scenario hash, seed, the resolved scenario TOML, horizon, record step, ...,
  the mjftc version and the command that created the store (``mjftc_version``, ``command``);

Chunk files. The zarr chunk of every array is one campaign chunk along ``run``; along
``time``, as many record times as the summary can hold for all runs at once
(:attr:`CampaignLayout.time_chunk`: the whole record up to about 7000 runs), so a campaign
chunk writes a few files per variable, and the summary reads few, large files (one array
of all metrics rather than one per metric: 80 small writes per chunk cost 0.24 s, measured).

Commit protocol. Chunk c owns a disjoint set of chunk files, each written atomically
(temporary name + rename) as zarr's LocalStore writes it (:class:`ChunkFiles`: the same
bytes, without zarr's machinery). A campaign chunk is committed when its id is added to
``DIR/ledger.json``, which is rewritten atomically after all its files are on disk, with
their keys and byte sizes (and, at creation, those of the empty store's metadata and
coordinates). A chunk that is not in the ledger (killed half-way) is recomputed and
rewritten whole by ``--resume``, so a run is never lost nor counted twice; so is a committed
chunk whose files are missing or of another size than recorded (:func:`verify`), and a
store whose metadata or coordinates changed is refused. Readers should take only committed chunks
(:func:`committed_runs`); an uncommitted region may hold stale or fill values.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import shutil
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import provenance
from ..errors import StorageError, UsageError
from ..io import atomic_write_text, read_input_text, staging_dir

__all__ = ["CampaignLayout", "Ledger", "create_store", "open_ledger", "write_chunk",
           "STORE_NAME", "LEDGER_NAME", "flatten_metrics", "chunk_files", "verify",
           "discard_chunks"]

STORE_NAME = "campaign.zarr"
LEDGER_NAME = "ledger.json"
FORMAT = "mjftc-campaign/2"
#: bytes of record (all runs, one block of times) the summary holds at once
BLOCK_MEMORY = 320 * 2**20

# run_metrics leaves that are not per-run quantities or are stored in their own variables
_SKIP = {"scenario", "seed", "run", "horizon", "control_rate", "settle_band", "diverged",
         "divergence"}


def flatten_metrics(d: dict, prefix: str = "") -> dict[str, float]:
    """Numeric leaves of a (nested) metrics dict, keyed by dotted path (lists 1-based)."""
    out: dict[str, float] = {}
    for k, v in d.items():
        if not prefix and k in _SKIP:
            continue
        if prefix == "" and k == "modes":
            continue  # stored as ``switches`` and ``time_in_mode``
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten_metrics(v, key + "."))
        elif isinstance(v, list):
            for j, x in enumerate(v):
                if x is None or isinstance(x, (int, float)) and not isinstance(x, bool):
                    out[f"{key}.{j + 1}"] = math.nan if x is None else float(x)
        elif v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)):
            out[key] = math.nan if v is None else float(v)
    return out


@dataclass(frozen=True)
class CampaignLayout:
    """Everything that fixes the shape of a store."""

    n_runs: int
    chunk: int
    n_time: int
    record_step: float  # s
    axes: tuple[str, ...]  # names of the x1 components
    n_modes: int
    metric_names: tuple[str, ...]
    #: the store has ``believed_t``, the mode the computer believed (a ledger written before
    #: it existed reads False: its store is read and resumed as it was)
    believed: bool = True

    @property
    def time_chunk(self) -> int:
        """Times per chunk file of the trajectories: as many as fit in BLOCK_MEMORY for all
        runs (the summary reads one time chunk of every run at a time)."""
        per_time = max(self.n_runs, 1) * (len(self.axes) + 4) * 8
        return max(1, min(self.n_time, BLOCK_MEMORY // per_time))

    @property
    def n_chunks(self) -> int:
        return (self.n_runs + self.chunk - 1) // self.chunk

    def bounds(self, c: int) -> tuple[int, int]:
        lo = c * self.chunk
        return lo, min(self.n_runs, lo + self.chunk)

    def to_json(self) -> dict:
        return {"n_runs": self.n_runs, "chunk": self.chunk, "n_time": self.n_time,
                "record_step": self.record_step, "axes": list(self.axes),
                "n_modes": self.n_modes, "metric_names": list(self.metric_names),
                "believed": self.believed}

    @classmethod
    def from_json(cls, d: dict) -> CampaignLayout:
        return cls(int(d["n_runs"]), int(d["chunk"]), int(d["n_time"]), float(d["record_step"]),
                   tuple(d["axes"]), int(d["n_modes"]), tuple(d["metric_names"]),
                   bool(d.get("believed", False)))


@dataclass
class Ledger:
    """``DIR/ledger.json``: identity of the campaign, the committed chunk ids, and the files
    each committed chunk wrote with their byte sizes (``files[c]``: key relative to the
    store -> bytes) and those of the empty store (``base``), so that ``--resume`` can tell
    data that is there from data the ledger only vouches for (:func:`verify`)."""

    path: Path
    scenario_hash: str
    seed: int
    layout: CampaignLayout
    completed: set[int]
    files: dict[int, dict[str, int]] = field(default_factory=dict)
    base: dict[str, int] | None = None

    def save(self) -> None:
        data = {"format": FORMAT, "scenario_hash": self.scenario_hash, "seed": self.seed,
                "layout": self.layout.to_json(), "completed": sorted(self.completed)}
        if self.base is not None:
            data["base"] = self.base
        data["files"] = {str(c): self.files[c] for c in sorted(self.files)
                         if c in self.completed}
        atomic_write_text(self.path, json.dumps(data, indent=1) + "\n")

    def commit(self, c: int, files: dict[str, int] | None = None) -> None:
        """Add chunk ``c`` (its ``files``: :func:`chunk_files` after its write)."""
        self.completed.add(int(c))
        if files is not None:
            self.files[int(c)] = dict(files)
        self.save()

    def forget(self, chunks) -> None:
        """Take ``chunks`` out of the committed set (their data are not there)."""
        for c in chunks:
            self.completed.discard(int(c))
            self.files.pop(int(c), None)
        self.save()

    @property
    def missing(self) -> list[int]:
        return [c for c in range(self.layout.n_chunks) if c not in self.completed]

    def tally(self) -> tuple[int, int, int, int]:
        """(committed chunks, chunks, committed runs, runs): what a one-line storage error
        says is kept."""
        lay = self.layout
        runs = sum(lay.bounds(c)[1] - lay.bounds(c)[0] for c in self.completed)
        return len(self.completed), lay.n_chunks, runs, lay.n_runs

    @property
    def complete(self) -> bool:
        return not self.missing


def _untrusted(out, why: str, kind: str = "campaign") -> UsageError:
    return UsageError(f"out={out}: cannot be trusted as a {kind} directory ({why}); start "
                      f"a new {kind} in another directory (nothing was changed)")


def open_ledger(out: Path) -> Ledger:
    """Read the ledger of an existing campaign directory (UsageError if there is none, or
    if it is unreadable or inconsistent: its chunk ids out of range, its records of files
    malformed)."""
    p = Path(out) / LEDGER_NAME
    try:
        # the records of a 10^6-run campaign's files take a few MB
        d = json.loads(read_input_text(p, "ledger", ValueError, limit=256 * 2**20))
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise ValueError
        lay = CampaignLayout.from_json(d["layout"])
        if lay.n_runs <= 0 or lay.chunk <= 0 or lay.n_time <= 0:
            raise ValueError
        done = {int(c) for c in d["completed"]}
        files = {int(c): {str(k): int(v) for k, v in f.items()}
                 for c, f in d.get("files", {}).items()}
        base = d.get("base")
        base = None if base is None else {str(k): int(v) for k, v in base.items()}
        led = Ledger(p, str(d["scenario_hash"]), int(d["seed"]), lay, done, files, base)
    except FileNotFoundError:
        raise UsageError(f"out={out}: not a campaign directory (no {LEDGER_NAME}); give the "
                         "directory of an earlier 'mjftc montecarlo' run or a new one") from None
    except (ValueError, KeyError, TypeError, AttributeError, RecursionError):
        raise UsageError(f"out={out}: {LEDGER_NAME} is unreadable or of another format; "
                         "start a new campaign in another directory") from None
    bad = sorted(c for c in led.completed if not 0 <= c < lay.n_chunks)
    if bad:
        raise _untrusted(out, f"{LEDGER_NAME} lists chunk {bad[0]}, but the campaign has "
                              f"chunks 0..{lay.n_chunks - 1}")
    return led


def _files_under(root: Path, sub: str) -> dict[str, int]:
    """Relative key -> byte size of every file under ``root / sub``."""
    out = {}
    base = root / sub
    if base.is_file():  # a 1-d array's chunk key is a file
        out[sub] = base.stat().st_size
    elif base.is_dir():
        for dirpath, _, names in os.walk(base):
            for nm in names:
                f = Path(dirpath) / nm
                out[f.relative_to(root).as_posix()] = f.stat().st_size
    return out


def _chunk_key(name: str, c: int, index: tuple[int, ...]) -> str:
    return "/".join([name, "c", *map(str, index), str(c)])


def chunk_files(out: Path, lay: CampaignLayout, c: int, store: str = STORE_NAME,
                index: tuple[int, ...] = ()) -> dict[str, int]:
    """The files of campaign chunk ``c`` in the store (key -> bytes): zarr's chunk keys
    ``NAME/c/<c>/...`` of every per-run array (a chunk all of fill value has no file).
    A sweep's point prepends its grid ``index`` (``NAME/c/<i>/<j>/<c>/...`` in ``store``)."""
    root = Path(out) / store
    files: dict[str, int] = {}
    for name in _variables(lay):
        files.update(_files_under(root, _chunk_key(name, c, index)))
    return files


def _base_files(root: Path, lay: CampaignLayout, rewritten=()) -> dict[str, int]:
    """The files of the empty store: metadata and coordinates (no chunk of data, nor of
    the ``rewritten`` arrays, whose data change after creation: a sweep's point_status)."""
    data = set(_variables(lay)) | set(rewritten)
    files = {}
    for dirpath, _, names in os.walk(root):
        for nm in names:
            key = (Path(dirpath) / nm).relative_to(root).as_posix()
            top = key.split("/", 1)[0]
            if top not in data or key == f"{top}/zarr.json":
                files[key] = (Path(dirpath) / nm).stat().st_size
    return files


def verify(out: Path, led, store: str = STORE_NAME, kind: str = "campaign") -> list:
    """Check a campaign directory (or a sweep's: ``store``, ``kind``) against its ledger
    before it is resumed.

    Raises UsageError (the directory cannot be trusted) when the store's metadata or
    coordinates are missing or changed in size; returns the committed chunks (a sweep's:
    (point, chunk) pairs) whose recorded files are missing or of another size (to be
    recomputed). A ledger written before files were recorded vouches for its chunks as
    before."""
    root = Path(out) / store
    if not (root / "zarr.json").is_file():
        raise _untrusted(out, f"{store}/zarr.json is missing", kind)
    if led.base is not None:
        for key, size in sorted(led.base.items()):
            f = root / key
            if not f.is_file():
                raise _untrusted(out, f"{store}/{key} is missing", kind)
            if f.stat().st_size != size:
                raise _untrusted(out, f"{store}/{key} has {f.stat().st_size} bytes, "
                                      f"the ledger recorded {size}", kind)
    damaged = []
    for c in sorted(led.completed):
        rec = led.files.get(c)
        if rec is None:
            continue
        for key, size in rec.items():
            f = root / key
            try:
                ok = f.stat().st_size == size
            except OSError:
                ok = False
            if not ok:
                damaged.append(c)
                break
    return damaged


def discard_chunks(out: Path, lay: CampaignLayout, chunks, store: str = STORE_NAME,
                   index: tuple[int, ...] = ()) -> None:
    """Remove every file of ``chunks`` from the store (they are recomputed whole); a
    sweep's point gives its grid ``index`` (as :func:`chunk_files`)."""
    root = Path(out) / store
    for c in chunks:
        for name in _variables(lay):
            p = root / _chunk_key(name, c, index)
            if p.is_dir():
                shutil.rmtree(p, ignore_errors=True)
            elif p.exists():
                p.unlink()


def _variables(lay: CampaignLayout):
    """name -> (dims, shape, chunks, dtype, fill) of every array of the store."""
    N, K, T, k, M = lay.n_runs, lay.chunk, lay.n_time, len(lay.axes), lay.n_modes
    tc = lay.time_chunk
    v = {"metrics": (("run", "metric"), (N, len(lay.metric_names)),
                     (K, max(1, len(lay.metric_names))), "float64", math.nan)}
    v["ise_e"] = (("run",), (N,), (K,), "float64", math.nan)
    v["diverged"] = (("run",), (N,), (K,), "bool", False)
    v["switches"] = (("run",), (N,), (K,), "int64", -1)
    v["time_in_mode"] = (("run", "mode"), (N, M), (K, M), "float64", math.nan)
    v["state_error_norm"] = (("run", "time"), (N, T), (K, tc), "float64", math.nan)
    v["fault_error_norm"] = (("run", "time"), (N, T), (K, tc), "float64", math.nan)
    v["attitude"] = (("run", "time", "axis"), (N, T, k), (K, tc, k), "float64", math.nan)
    v["mode_t"] = (("run", "time"), (N, T), (K, tc), "int8", -1)
    if lay.believed:
        v["believed_t"] = (("run", "time"), (N, T), (K, tc), "int8", -1)
    return v


_DOC = {
    "metrics": ("", "per-run metrics of mjftc.analysis.metrics.run_metrics, named by "
                    "coordinate 'metric' (units as in metrics.json)"),
    "ise_e": ("s", "int_0^T ||e||^2 dt, e = [x - xhat; g - ghat], trapezoid on the record"),
    "diverged": ("", "run left simulation.divergence_bound or became non-finite"),
    "switches": ("", "number of mode switches of the run's path"),
    "time_in_mode": ("s", "time spent in each mode (exact, from the path)"),
    "state_error_norm": ("", "||x - xhat|| on the decimated record"),
    "fault_error_norm": ("", "||g - ghat|| on the decimated record"),
    "attitude": ("rad", "x1 (the attitude for the quadrotor) on the decimated record"),
    "mode_t": ("", "mode at the record times, 0-based (files show mode + 1); -1 diverged"),
    "believed_t": ("", "the mode the flight computer believed at the record times "
                       "([mode_information]; mode_t where it is known), 0-based; -1 diverged"),
}


def _codec():
    """Blosc LZ4 with byte shuffle. On a chunk of the paper's record it writes in 9 ms and
    stores 67 % of the raw size, where zarr's default Zstd (level 0) takes 28 ms for 70 %
    (measured); the writer shares the machine with the kernel, so a cheap codec is faster."""
    from zarr.codecs import BloscCodec

    return BloscCodec(cname="lz4", clevel=1, shuffle="shuffle")


@contextmanager
def building(out: Path, what: str):
    """Build a store directory: yields a staging directory beside ``out`` (absent or an
    empty directory), renamed into place when the block ends; on any error it is removed,
    and an OSError (read-only, no space) becomes one line naming ``out`` and ``what``."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = staging_dir(out)
    try:
        yield tmp
        if out.exists():
            out.rmdir()  # only an empty directory gets here
        os.replace(tmp, out)
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise StorageError(f"out={out}: {exc.strerror or exc} while creating the {what} "
                           "store; nothing was written; choose a directory on a writable "
                           "file system with free space") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def write_coordinates(g, lay: CampaignLayout) -> None:
    """The coordinate arrays run, time, mode, axis and metric of a store's group."""
    for name, vals, unit in (("run", np.arange(lay.n_runs), ""),
                             ("time", np.arange(lay.n_time) * lay.record_step, "s"),
                             ("mode", np.arange(1, lay.n_modes + 1), ""),
                             ("axis", np.array(lay.axes, dtype=str), ""),
                             ("metric", np.array(lay.metric_names, dtype=str), "")):
        a = g.create_array(name, shape=vals.shape, chunks=vals.shape if vals.size else (1,),
                           dtype=vals.dtype if name not in ("axis", "metric") else str,
                           dimension_names=(name,))
        a[...] = vals
        a.attrs["units"] = unit


def consolidate(store: Path) -> None:
    """zarr's consolidated metadata of ``store`` (one read opens it)."""
    import warnings

    import zarr

    with warnings.catch_warnings():  # "consolidated metadata is not in the v3 spec"
        warnings.simplefilter("ignore")
        zarr.consolidate_metadata(str(store))


def create_store(out: Path, lay: CampaignLayout, attrs: dict, scenario_hash: str,
                 seed: int) -> Ledger:
    """Create ``out`` (absent or an empty directory) with an empty store and ledger, atomically.

    Everything is built in a staging directory beside ``out`` and renamed into place.
    """
    import zarr

    out = Path(out)
    with building(out, "campaign") as tmp:
        g = zarr.open_group(str(tmp / STORE_NAME), mode="w", zarr_format=3)
        g.attrs.update({**attrs, **provenance.record(scenario_hash)})
        for name, (dims, shape, chunks, dtype, fill) in _variables(lay).items():
            a = g.create_array(name, shape=shape, chunks=chunks, dtype=dtype, fill_value=fill,
                               dimension_names=dims, compressors=_codec())
            unit, desc = _DOC[name]
            a.attrs.update({"units": unit, "description": desc})
        write_coordinates(g, lay)
        consolidate(tmp / STORE_NAME)
        led = Ledger(tmp / LEDGER_NAME, scenario_hash, int(seed), lay, set(),
                     base=_base_files(tmp / STORE_NAME, lay))
        led.save()
    led.path = out / LEDGER_NAME
    return led


def read_attrs(root: Path) -> dict:
    """The attributes of the zarr v3 group at ``root`` (a store), read from its
    ``zarr.json`` as zarr reads them, without importing zarr (0.2-0.3 s of a campaign's
    command otherwise, measured). Raises OSError or ValueError for a missing or damaged
    file."""
    import json

    doc = json.loads((Path(root) / "zarr.json").read_text())
    if not isinstance(doc, dict) or doc.get("node_type") != "group" \
            or not isinstance(doc.get("attributes", {}), dict):
        raise ValueError(f"{root}/zarr.json: not the metadata of a zarr group")
    return dict(doc.get("attributes", {}))


def open_store(out: Path, mode: str = "r+", name: str = STORE_NAME):
    import zarr

    return zarr.open_group(str(Path(out) / name), mode=mode, zarr_format=3)


def write_chunk(group, lay: CampaignLayout, c: int, data: dict) -> None:
    """Write the arrays of chunk ``c`` into their (disjoint) region of every variable;
    ``group``: a zarr group of the store or its :class:`ChunkFiles`."""
    lo, hi = lay.bounds(c)
    names = _variables(lay)
    for name, arr in data.items():
        if name not in names:  # believed_t, for a store made before it (lay.believed False)
            continue
        a = group[name]
        if arr.shape[0] != hi - lo:
            raise ValueError(f"chunk {c}: {name} has {arr.shape[0]} runs, expected {hi - lo}")
        if isinstance(a, _Direct) and a.chunks[0] == lay.chunk:
            # one file per chunk of the other dimensions (the time blocks)
            rest = [range(0, n, k) for n, k in zip(a.shape[1:], a.chunks[1:], strict=True)]
            for starts in itertools.product(*rest):
                sl = tuple(slice(s, s + k) for s, k in zip(starts, a.chunks[1:], strict=True))
                a.write_block((c, *(s // k for s, k in zip(starts, a.chunks[1:], strict=True))),
                              arr[(slice(None), *sl)])
        else:
            a[lo:hi] = arr


# ------------------------------------------------------------------ direct chunk files
# A campaign chunk is written (and the summary reads the record) as zarr would, file for
# file, without zarr's asynchronous machinery: for the arrays create_store makes (regular
# grid, "/" chunk keys, bytes + Blosc codecs, no storage transformer) a chunk file is the
# Blosc-compressed C-order bytes of the whole chunk (an edge chunk padded with the fill
# value), and a chunk all of fill value has no file (zarr's write_empty_chunks=False).
# Through zarr, one chunk's ten array writes cost 56 ms of CPU, of which 8 ms are the
# compression (measured, 256 runs of the paper); about 1.9 CPU-s of a 10^4-run campaign.
# An array of any other form (a store of another zarr or codec) goes through zarr.
_DTYPES = {"float64": "<f8", "int64": "<i8", "int8": "i1", "bool": "?"}


@dataclass(frozen=True)
class _Direct:
    """One array of a store, read and written chunk file by chunk file."""

    root: Path
    name: str
    shape: tuple[int, ...]
    chunks: tuple[int, ...]
    dtype: np.dtype
    fill: object
    codec: object  # numcodecs.Blosc

    def key(self, index) -> Path:
        return self.root.joinpath(self.name, "c", *map(str, index))

    def _is_fill(self, a: np.ndarray) -> bool:
        """Whether every element is the fill value. The first element answers for nearly
        every block of a campaign, so the whole block is compared only when it may be fill
        (a pass over the block and its boolean copy each, 1.5 ms of a chunk's 24 ms write
        otherwise, measured)."""
        first = a[(0,) * a.ndim]
        if isinstance(self.fill, float) and math.isnan(self.fill):
            return bool(np.isnan(first)) and bool(np.isnan(a).all())
        return bool(first == self.fill) and bool((a == self.fill).all())

    def write_block(self, index, block: np.ndarray) -> None:
        """Chunk ``index`` from ``block`` (its in-bounds part), padded with the fill value."""
        if block.shape != self.chunks:
            full = np.full(self.chunks, self.fill, self.dtype)
            full[tuple(slice(0, s) for s in block.shape)] = block
            block = full
        path = self.key(index)
        if self._is_fill(block):
            path.unlink(missing_ok=True)
            return
        data = self.codec.encode(np.ascontiguousarray(block, self.dtype))
        path.parent.mkdir(parents=True, exist_ok=True)
        _atomic_put(path, data)

    def read_block(self, index) -> np.ndarray:
        """The whole chunk ``index`` (fill value where it has no file)."""
        try:
            raw = self.key(index).read_bytes()
        except FileNotFoundError:
            return np.full(self.chunks, self.fill, self.dtype)
        return np.frombuffer(self.codec.decode(raw), self.dtype).reshape(self.chunks)

    def __getitem__(self, key):
        """``a[...]``, ``a[lo:hi]``, ``a[:, t0:t1]``, ... (slices of step 1 only)."""
        region = _region(key, self.shape)
        if region is None:  # another kind of index: zarr reads it
            import zarr

            return np.asarray(zarr.open_array(str(self.root / self.name), mode="r")[key])
        out = np.empty(tuple(b - a for a, b in region), self.dtype)
        ranges = [range(a // c, (b + c - 1) // c) for (a, b), c in zip(region, self.chunks,
                                                                     strict=True)]
        for index in itertools.product(*ranges):
            blk = self.read_block(index)
            src, dst = [], []
            for (a, b), i, c in zip(region, index, self.chunks, strict=True):
                lo, hi = max(a, i * c), min(b, (i + 1) * c)
                src.append(slice(lo - i * c, hi - i * c))
                dst.append(slice(lo - a, hi - a))
            out[tuple(dst)] = blk[tuple(src)]
        return out


def _region(key, shape) -> list[tuple[int, int]] | None:
    """(start, stop) per dimension of a basic index of slices (step 1) and one Ellipsis."""
    key = key if isinstance(key, tuple) else (key,)
    if sum(k is Ellipsis for k in key) > 1:
        return None
    if Ellipsis in key:
        i = key.index(Ellipsis)
        key = key[:i] + (slice(None),) * (len(shape) - len(key) + 1) + key[i + 1:]
    key = key + (slice(None),) * (len(shape) - len(key))
    if len(key) != len(shape) or not all(isinstance(k, slice) for k in key):
        return None
    out = []
    for k, n in zip(key, shape, strict=True):
        a, b, s = k.indices(n)
        if s != 1:
            return None
        out.append((a, max(a, b)))
    return out


def _atomic_put(path: Path, data) -> None:
    """As zarr's LocalStore puts a key: a temporary name beside it, then a rename."""
    import uuid

    tmp = path.with_suffix(f".{uuid.uuid4().hex}.partial")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _direct_array(root: Path, name: str) -> _Direct | None:
    """The array ``name`` of the store at ``root`` for direct chunk files, or None when it
    is not of the form create_store makes (then zarr reads and writes it)."""
    try:
        meta = json.loads((root / name / "zarr.json").read_text())
        if meta.get("zarr_format") != 3 or meta.get("node_type") != "array":
            return None
        if meta.get("storage_transformers") or meta["chunk_grid"]["name"] != "regular":
            return None
        cke = meta["chunk_key_encoding"]
        if cke["name"] != "default" or cke.get("configuration", {}).get("separator", "/") != "/":
            return None
        dt = _DTYPES.get(meta["data_type"])
        codecs = meta["codecs"]
        if dt is None or len(codecs) != 2 or codecs[0]["name"] != "bytes" \
                or codecs[1]["name"] != "blosc":
            return None
        dtype = np.dtype(dt)
        endian = codecs[0].get("configuration", {}).get("endian")
        if dtype.itemsize > 1 and endian != "little":
            return None
        b = codecs[1]["configuration"]
        shuffle = {"noshuffle": 0, "shuffle": 1, "bitshuffle": 2}[b["shuffle"]]
        from numcodecs import Blosc

        # the codec zarr's BloscCodec builds (zarr/codecs/blosc.py): the same bytes
        codec = Blosc(cname=b["cname"], clevel=int(b["clevel"]), shuffle=shuffle,
                      blocksize=int(b.get("blocksize", 0)), typesize=int(b["typesize"]))
        fill = meta["fill_value"]
        if dtype.kind == "f":
            fill = {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}.get(
                fill, fill)
            if not isinstance(fill, (int, float)):
                return None
            fill = float(fill)
        elif dtype.kind == "b":
            if not isinstance(fill, bool):
                return None
        elif not isinstance(fill, int) or isinstance(fill, bool):
            return None
        return _Direct(root, name, tuple(meta["shape"]),
                       tuple(meta["chunk_grid"]["configuration"]["chunk_shape"]), dtype, fill,
                       codec)
    except (OSError, ValueError, KeyError, TypeError, AttributeError, ImportError):
        return None


class ChunkFiles:
    """The data arrays of a campaign store, written and read chunk file by chunk file
    where their form allows (:class:`_Direct`), through zarr otherwise: what the campaign
    writes its chunks to (:func:`write_chunk`) and its summary reads (``grp[name][...]``,
    as of a zarr group)."""

    def __init__(self, out: Path, lay: CampaignLayout, mode: str = "r+",
                 store: str = STORE_NAME):
        self.root = Path(out) / store
        self.mode = mode
        self.store = store
        self.out = Path(out)
        self._direct = {name: _direct_array(self.root, name) for name in _variables(lay)}
        self._zarr = None

    @property
    def group(self):
        if self._zarr is None:
            self._zarr = open_store(self.out, self.mode, self.store)
        return self._zarr

    @property
    def attrs(self) -> dict:
        return read_attrs(self.root)

    def __getitem__(self, name):
        d = self._direct.get(name)
        return d if d is not None else self.group[name]

    def __contains__(self, name) -> bool:
        return name in self._direct or name in self.group
