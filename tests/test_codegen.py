"""The kernel generator: where the generated code goes, and what it depends on."""

import numpy as np
from conftest import matrices_scenario

from mjftc.scenario.assemble import build_problem
from mjftc.sim.engine import structure
from mjftc.sim.kernel import codegen


def test_structure_ignores_values_even_zero_and_equal_patterns():
    """Issue 16: any value edit reuses the compiled kernel, even one that turns entries zero
    or equal in every mode; only the specialised kernel (on request) depends on them."""
    pb = build_problem(matrices_scenario())
    st, _ = structure(pb)
    assert not st.specialized
    sc = matrices_scenario(controller={"law": "pd", "kp": 4.0, "kd": 3.0})
    assert structure(build_problem(sc))[0] == st  # the law is a run-time argument
    sc2 = matrices_scenario()
    sc2.plant.B = [(np.asarray(b, float) * 1.5).tolist() for b in sc2.plant.B]  # values only
    assert structure(build_problem(sc2))[0] == st
    sc3 = matrices_scenario()
    sc3.plant.B = [sc3.plant.B[0], sc3.plant.B[0]]  # B now equal in both modes
    assert structure(build_problem(sc3))[0] == st
    sc4 = matrices_scenario()
    A4 = np.array(sc4.plant.A, float)
    A4[:, A4.shape[1] // 2:, :] = 0.0  # the lower blocks A21, A22 zero in every mode
    sc4.plant.A = A4.tolist()
    assert structure(build_problem(sc4))[0].key == st.key
    # the specialised kernel keeps the old contract: a new pattern is a new structure
    sp = structure(pb, specialize=True)[0]
    assert sp.specialized and sp != st
    assert structure(build_problem(sc2), specialize=True)[0] == sp
    assert structure(build_problem(sc3), specialize=True)[0] != sp


def test_general_kernel_reads_every_entry():
    """The general source has no structural zero and no hoisted constant: each entry of
    every matrix is read from the lane-major copies (so its values are run-time data)."""
    st, _ = structure(build_problem(matrices_scenario()))
    src = st.source
    assert "kc_" not in src
    n = st.n
    for i in range(n):
        for j in range(n):
            assert src.count(f"ML[{i * n + j} * L + q]") >= 4  # A_ij in the four RK4 stages


def test_unwritable_cache_dir_falls_back_to_a_private_temporary_one(tmp_path, monkeypatch):
    """(Simulated: the suite may run as root, who can write anywhere.)"""
    monkeypatch.setenv("MJFTC_KERNEL_CACHE", str(tmp_path / "ro"))
    real = codegen._write

    def write(path, text):
        if str(path).startswith(str(tmp_path / "ro")):
            raise PermissionError(13, "Permission denied", str(path))
        real(path, text)

    monkeypatch.setattr(codegen, "_write", write)
    st, _ = structure(build_problem(matrices_scenario()))
    path = codegen._path(st)
    codegen._LOADED.pop(st.key, None)
    k = codegen.kernel_for(st)  # imported, not yet compiled (numba compiles on first call)
    assert not path.exists()
    assert codegen._fallback(path).exists()
    assert k.__code__.co_filename == str(codegen._fallback(path))
    codegen._LOADED.pop(st.key, None)  # later tests load the kernel from the real cache
