"""A controller law defined in this file alone: registered, it runs through the scenario
schema, the numpy reference loop, the compiled kernel and ``compare``, no other file changed."""

from typing import Literal

import numpy as np
import pytest
from conftest import matrices_scenario
from pydantic import Field

from mjftc.analysis.comparison import run_comparison
from mjftc.api import prepare
from mjftc.control import CONTROLLERS, ControllerLaw, ControllerParams
from mjftc.errors import ScenarioError
from mjftc.scenario.schema import dump_scenario, scenario_from_dict
from mjftc.sim.engine import simulate_problem
from mjftc.sim.reference import reference_run


class SatPDParams(ControllerParams):
    law: Literal["satpd"] = "satpd"
    kp: float = Field(16.0, gt=0)
    kd: float = Field(8.0, gt=0)
    amax: float = Field(1.5, gt=0, description="rad/s^2, acceleration limit")


class SaturatedPD(ControllerLaw):
    """a_des = sat(-kp z1 - kd z1', amax)."""

    name = "satpd"
    Params = SatPDParams
    kernel_names = ("kp", "kd", "amax")

    def kernel_values(self):
        c = self.params
        return np.array([np.full(self.k, float(v)) for v in (c.kp, c.kd, c.amax)])

    def accel(self, z1, z1d):
        c = self.params
        return np.clip(-c.kp * z1 - c.kd * z1d, -c.amax, c.amax)

    @classmethod
    def emit(cls, a, v):
        return [f"pdv = -{v('kp')} * z1_{a} - {v('kd')} * z1d_{a}",
                f"ad_{a} = min({v('amax')}, max(-{v('amax')}, pdv))"]


@pytest.fixture(scope="module", autouse=True)
def satpd():
    CONTROLLERS.register(SaturatedPD)
    yield SaturatedPD
    CONTROLLERS.unregister("satpd")


def _scenario(**controller):
    return matrices_scenario(controller={"law": "satpd", **controller},
                             markov={"generator": [[-2.0, 2.0], [3.0, -3.0]]},
                             simulation={"horizon": 1.5, "seed": 3})


def test_schema_takes_the_new_law_and_rejects_other_laws_gains():
    sc = _scenario(amax=2.0)
    assert type(sc.controller) is SatPDParams and sc.controller.amax == 2.0
    assert "amax = 2.0" in dump_scenario(sc)
    with pytest.raises(ScenarioError, match="'amax' belongs to law = 'satpd', not law = 'pd'"):
        matrices_scenario(controller={"law": "pd", "amax": 1.0})
    with pytest.raises(ScenarioError, match="unknown key 'controller.epsilon'"):
        _scenario(epsilon=3.0)
    with pytest.raises(ScenarioError, match=r"controller.amax: Input should be greater than 0"):
        _scenario(amax=-1.0)
    d = {"controller": {"law": "satpdd"}}
    with pytest.raises(ScenarioError, match="did you mean 'satpd'"):
        scenario_from_dict(d, "test")


def test_kernel_equals_reference_and_saturation_is_active():
    sc, pb = prepare(_scenario())
    res = simulate_problem(pb, seed=3, runs=2)
    assert sum(p.n_switches for p in res.paths) > 0
    for q in range(2):
        ref = reference_run(pb, 3, q)
        for k in ("x", "xhat", "ghat", "u"):
            assert np.max(np.abs(getattr(res, k)[q] - getattr(ref, k))) < 1e-9, k
    # the limit binds at the start (|kp z1| = 16 * 0.3 > 1.5): the law is the one simulated
    ades = np.array([pb.controller.accel(xh[:2] - pb.xd, xh[2:]) for xh in res.xhat[0]])
    assert np.max(np.abs(ades)) == pytest.approx(1.5)


def test_compare_runs_the_new_law_next_to_packaged_ones():
    vs = run_comparison(_scenario(), ["fafe"], ["satpd", "pd"], seed=3)
    assert [v.controller for v in vs] == ["satpd", "pd"]
    assert vs[0].tuning.startswith("scenario")
    assert not np.array_equal(vs[0].result.u, vs[1].result.u)
    assert all(not v.result.diverged[0] for v in vs)
