"""The closed-loop kernel, written for the structure of a problem and compiled once per structure.

:mod:`mjftc.sim.kernel.template` is the kernel with its hot sections left out; this module
writes those sections for one :class:`Structure` (dimensions, the controller laws it
serves, and the kind of every matrix entry: zero in every mode, one value in every mode, or
mode-dependent), as straight-line code in one loop over the lanes, and compiles the result
with numba. The code of each section comes from its component: the observer's
(:meth:`mjftc.estimation.fafe.FAFEObserver.emit_correct`, ``emit_predict``), each controller
law's (:meth:`mjftc.control.ControllerLaw.emit`), the linear plant's RK4 (here). The source
goes to the kernel cache directory (``$MJFTC_KERNEL_CACHE``, default
``~/.cache/mjftc/kernels``), named by a hash of the source itself and of the helper kernels,
so numba caches its machine code beside it: each structure compiles once per machine, and
any change to any emitter names a new file. Gains, matrices and signals stay run-time
arguments: a new gain or plant value with the same zero pattern reuses the compiled kernel.

The generated sums follow the order of the generic loops of the template (zero, then the
terms in index order), so each lane computes the same bits in the fused and generic branches
(tested against the generic branch and against a run alone).
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import sections as sec
from .args import ARG_NAMES
from .lockstep import lockstep
from .single_assign import single_assignment

__all__ = ["Structure", "kernel_for", "kernel_source", "kernel_cache_dir", "is_compiled",
           "is_loaded"]

_LOADED: dict = {}  # key -> the imported kernel module of that structure


def kernel_cache_dir() -> Path:
    d = os.environ.get("MJFTC_KERNEL_CACHE")
    return Path(d) if d else Path.home() / ".cache" / "mjftc" / "kernels"


@dataclass(frozen=True)
class Structure:
    """What the generated code depends on; everything else is a run-time argument."""

    n: int
    m: int
    r: int
    p: int
    kk: int
    nsig_f: int
    nsig_g: int
    # per matrix of MATS: tuple of rows of entry kinds (0 zero, 1 constant, 2 mode-dependent);
    # () for the general kernel, which reads every entry (values never change the code)
    kinds: tuple
    laws: tuple = ()  # controller laws served, by name; the kernel's ``law`` indexes it
    # the observer law and plant kind whose code the kernel runs: not in the source's header,
    # so components with the same code (fafe and conventional; quadrotor and matrices) give
    # the same source, hence the same key and kernel file
    observer: str = field(default="fafe", repr=False)
    plant: str = field(default="quadrotor", repr=False)

    @classmethod
    def of(cls, *, n, m, r, p, kk, nsig_f, nsig_g, kinds=None, laws, observer="fafe",
           plant="quadrotor") -> Structure:
        ks = () if kinds is None else tuple(
            tuple(tuple(int(v) for v in row) for row in np.asarray(k)) for k in kinds)
        return cls(int(n), int(m), int(r), int(p), int(kk), int(nsig_f), int(nsig_g), ks,
                   tuple(laws), str(observer), str(plant))

    @property
    def specialized(self) -> bool:
        """Whether the code is specialised on the entry kinds (zeros left out, constants
        hoisted): faster, but a value edit that makes an entry zero or equal in every mode
        is a new structure, hence a compile."""
        return bool(self.kinds)

    def kind(self, mat: str) -> tuple:
        if self.kinds:
            return self.kinds[sec.MATS.index(mat)]
        a, b = sec.shape(self, mat)
        return ((2,) * b,) * a

    @property
    def source(self) -> str:
        """The kernel module's text: the generated code with one name per assignment in its
        straight-line loops (single_assign.py; made only when the file is written)."""
        return _renamed(self)

    @property
    def key(self) -> str:
        """Hash of the generated source, the helper kernels, the renaming's code and numba's
        version: a change to any of them names new kernel files, so a stale compiled kernel
        is never loaded."""
        return _source_and_key(self)[1]


@functools.lru_cache(maxsize=64)
def _source_and_key(st: Structure) -> tuple[str, str]:
    """Generated once per structure and process (a few ms; an equal structure built again by
    the next simulation of the same problem finds it here)."""
    import numba

    src = kernel_source(st)
    h = hashlib.blake2b(digest_size=10)
    h.update(src.encode())
    h.update((Path(__file__).parent / "lanes.py").read_bytes())
    # the file holds the source renamed by single_assign.py: its code is in the key, so a
    # cached kernel needs no renaming (0.1 s a structure) to be found
    h.update((Path(__file__).parent / "single_assign.py").read_bytes())
    h.update((Path(__file__).parent / "lockstep.py").read_bytes())
    for helper in _own_template(st)[1]:
        h.update((Path(__file__).parent / helper).read_bytes())
    h.update(numba.__version__.encode())
    return src, h.hexdigest()


@functools.lru_cache(maxsize=16)
def _renamed(st: Structure) -> str:
    """The generated source with one name per assignment in the straight-line loops: the
    same code for the compiler's back end, a smaller SSA pass for its front end (numba
    rebuilds single assignment once per name defined more than once; single_assign.py)."""
    return lockstep(single_assignment(_source_and_key(st)[0]))


def _own_template(st: Structure) -> tuple[str | None, tuple[str, ...]]:
    """(template file, helper modules hashed into the key) of a plant kind that brings its
    own kernel template (the rotor vehicle), or (None, ("draws.py",)) for the linear kinds'
    :mod:`.template`."""
    plant = sec._plant_law(st)
    # the linear kinds' template imports the sensor draws (draws.py) besides lanes.py
    return (getattr(plant, "kernel_template", None),
            tuple(getattr(plant, "kernel_helpers", ("draws.py",))))


def _complete(tmpl: str, blocks: dict) -> str:
    out = []
    for line in tmpl.splitlines(keepends=True):
        s = line.strip()
        if s.startswith("#@"):
            blk = blocks[s[2:]]
            indent = line[: len(line) - len(line.lstrip())]
            out.append(blk if isinstance(blk, str) else blk.text(indent))
        else:
            out.append(line)
    return "".join(out)


#: the rotor kernel's work-array rows beyond the linear kernel's (:func:`.sections.rows`):
#: rotor speeds, commands, the measurement, the gyro bias, the saturation flag, the rotors'
#: effectiveness in the lane's true mode
ROTOR_ROWS = (("RX", 4), ("CMD", 4), ("YM", None), ("BIAS", 3), ("SATF", 1), ("EFF", 4))


def rotor_rows(st: Structure) -> tuple[dict, dict]:
    w, ml = sec.rows(st)
    o = w["NROWS"]
    for name, size in ROTOR_ROWS:
        w[name] = o
        o += st.p if size is None else size
    w["NROWS"] = o
    return w, ml


def _rotor_kernel_source(st: Structure, template: str) -> str:
    """The source of a plant kind with its own template (:mod:`.template_rotors`): the
    linear kernel's work-array layout and rows beyond it (:func:`rotor_rows`), the observer's
    and the control laws' code from the components (the believed mode's lane copies), the
    measurement and correction written here, the signature
    :class:`.args.RotorKernelArgs`'."""
    from .args import ROTOR_ARG_NAMES

    w, ml = rotor_rows(st)
    # the plant kind (its template) but not the observer law: laws with the same code
    # (fafe, conventional, eso) share the source, hence one compiled kernel
    head = [f"# generated by mjftc.sim.kernel.codegen for {st!r}, plant '{st.plant}'"]
    head += [f"O_{k} = {v}" for k, v in w.items() if k != "NROWS"] + [f"NROWS = {w['NROWS']}"]
    head += [f"M_{k.upper()} = {v}" for k, v in ml.items() if k != "NML"]
    head += [f"NML = {ml['NML']}"]
    params = sec.Emit()
    for k in range(0, len(ROTOR_ARG_NAMES), 8):
        params(", ".join(ROTOR_ARG_NAMES[k:k + 8]) + ",")
    ctx = sec.Ctx(st, w, ml)
    n, p, kk = st.n, st.p, st.kk
    meas = sec.Emit()
    meas("for q in range(nl):")
    ctx.load(meas, 1, ("X", "x", n))
    for a in range(p):
        ctx.sum(meas, 1, "yv", "0.0", [f"Ctl[{a}, {j}, q] * x_{j}" for j in range(n)])
        meas(f"{ctx.w('YM', a)} = yv", 1)
    corr = sec.Emit()
    corr("for q in range(nl):")
    ctx.load(corr, 1, ("XH", "xh", n))
    sec._observer_law(st).emit_correct_measured(corr, 1, ctx, lambda a: f"ybuf[seen, {a}, q]")
    for a in range(kk):
        corr(f"{ctx.w('Z1', a)} = xh_{a} - xd_{a}", 1)
        corr(f"{ctx.w('Z1D', a)} = xh_{kk + a}", 1)
    blocks = {"HEADER": "\n".join(head) + "\n", "HOIST": sec.hoist(st, w, ml),
              "MEASURE": meas, "CORRECT": corr, "CONTROL": sec.control(st, w, ml),
              "OBSERVER": sec.observer(st, w, ml), "PARAMS": params, "ARGS": params}
    return _complete((Path(__file__).parent / template).read_text(), blocks)


def kernel_source(st: Structure) -> str:
    """The complete source of the kernel module for structure ``st``."""
    own = _own_template(st)[0]
    if own is not None:
        return _rotor_kernel_source(st, own)
    w, ml = sec.rows(st)
    head = [f"# generated by mjftc.sim.kernel.codegen for {st!r}"]
    head += [f"O_{k} = {v}" for k, v in w.items() if k != "NROWS"] + [f"NROWS = {w['NROWS']}"]
    head += [f"M_{k.upper()} = {v}" for k, v in ml.items() if k != "NML"]
    head += [f"NML = {ml['NML']}"]
    my, corr = sec.measure_flight(st, w, ml)
    blocks = {"HEADER": "\n".join(head) + "\n", "HOIST": sec.hoist(st, w, ml),
              "MEASURE": sec.measure(st, w, ml), "MEASURE_Y": my, "CORRECT_MEASURED": corr,
              "CONTROL": sec.control(st, w, ml),
              "OBSERVER": sec.observer(st, w, ml), "PLANT": sec.plant(st, w, ml),
              "PLANT_BU": sec.plant(st, w, ml, "emit_bu"),
              "PLANT_SEGMENT": sec.plant(st, w, ml, "emit_segment"),
              "DIVERGE": sec.diverge(st, w)}
    tmpl = (Path(__file__).parent / "template.py").read_text()
    params = sec.Emit()
    for k in range(0, len(ARG_NAMES), 8):
        params(", ".join(ARG_NAMES[k:k + 8]) + ",")
    blocks["PARAMS"] = params
    blocks["ARGS"] = params
    return _complete(tmpl, blocks)


def _path(st: Structure) -> Path:
    return kernel_cache_dir() / f"mjftc_kernel_{st.key}.py"


def _fallback(path: Path) -> Path:
    """Where the kernel goes when the cache directory is not writable: a private directory
    of this user under the system's temporary directory."""
    return Path(tempfile.gettempdir()) / f"mjftc-kernels-{os.getuid()}" / path.name


def _write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".kernel.", suffix=".py", dir=path.parent)
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)  # the same content from any racing process: atomic either way


def kernel_for(st: Structure):
    """The kernel for structure ``st`` (``run_kernel``: its compiled ``_block``, a numba
    dispatcher, over the blocks of runs): written, imported and compiled on first use, from
    numba's cache afterwards."""
    return _module(st).run_kernel


def block_for(st: Structure):
    """The compiled ``_block(b, *args)`` of structure ``st`` (what ``run_kernel`` runs for
    every block, with the arguments in :data:`.args.ARG_NAMES` order): for
    :func:`.pipeline.run_segments`."""
    return _module(st)._block


def _module(st: Structure):
    """The kernel module of ``st``, its file written and imported once per process."""
    key = st.key
    hit = _LOADED.get(key)
    if hit is not None:
        return hit
    path = _path(st)
    if not path.exists():
        try:
            _write(path, st.source)
        except OSError:  # an unwritable cache directory
            path = _fallback(path)
            if not path.exists():
                _write(path, st.source)
    name = f"mjftc_kernel_{key}"
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    _LOADED[key] = mod
    return mod


def is_loaded(st: Structure) -> bool:
    """Whether this process has loaded the kernel of ``st`` already."""
    return st.key in _LOADED


def is_compiled(st: Structure) -> bool:
    """Whether the kernel of ``st`` is loaded or in numba's disk cache (numba's private
    cache index; on any surprise, False: the caller only prints a note)."""
    try:
        if not (_path(st).exists() or _fallback(_path(st)).exists()):
            return False
        k = _module(st)._block  # the compiled part (run_kernel is run_blocks over it)
        return bool(k.signatures) or bool(k._cache._cache_file._load_index())
    except Exception:
        return False
