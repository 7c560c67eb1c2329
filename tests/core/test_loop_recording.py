"""core.loop.run_loop records a period as one flat row where the controller and the hardware offer
theirs (signal_row, diagnostics_row) and flattens their mappings where they do not: the same trace;
a period that does not fit the first period's layout is recorded by name."""

import numpy as np

from controller.sofntsm import Sofntsm
from controller.two_link import TwoLinkArm
from core.hardware import JointSample
from core.loop import GridReference, run_loop
from core.references import paper_reference

DT, N = 1e-3, 300


class PointMasses:
    """Two unit masses, torque in, state out, with a true state and a load as diagnostics."""

    n_joints = 2

    def __init__(self):
        self._k, self._q, self._qdot = 0, np.array([0.2, 2.1]), np.zeros(2)

    def start(self, t0):
        self._k, self._q, self._qdot = 0, np.array([0.2, 2.1]), np.zeros(2)

    def read(self):
        return JointSample(self._k * DT, self._q.copy(), self._qdot.copy())

    def write(self, tau):
        self._qdot = self._qdot + DT * (np.asarray(tau) - 20.0 * self._qdot) / 10.0
        self._q = self._q + DT * self._qdot
        self._k += 1

    def applied(self):
        return np.array([1.0, 2.0]) * self._k

    def diagnostics(self):
        return {"q_true": self._q.copy(), "load": 1.5 + self._k}

    def events(self):
        return []

    def stop(self):
        pass


class PointMassesWithRows(PointMasses):
    def diagnostics_layout(self):
        return {"q_true": (2,), "load": ()}

    def diagnostics_row(self):
        return [*self._q.tolist(), 1.5 + self._k]


class MappingsOnly:
    """The controller seen through signals() only, as a controller without signal_row."""

    def __init__(self, controller):
        self.n_joints, self.period_s = controller.n_joints, controller.period_s
        self.reset, self.step, self.signals = controller.reset, controller.step, controller.signals


def run(hardware, wrap=lambda controller: controller):
    reference = GridReference(paper_reference(), 0.0, DT, N)
    controller = Sofntsm(TwoLinkArm.paper_nominal(), reference, period_s=DT)
    return run_loop(wrap(controller), hardware, reference, DT, N).trace


def test_flat_rows_and_flattened_mappings_give_the_same_trace():
    fast = run(PointMassesWithRows())
    slow = run(PointMasses(), MappingsOnly)
    assert fast.names() == slow.names()
    assert fast.names()[:6] == ["t", "q", "qdot", "q_desired", "qdot_desired", "tau"]
    assert fast.names()[-1] == "tau_applied" and "sigma" in fast.names() and "load" in fast.names()
    for name in fast.names():
        assert fast[name].tobytes() == slow[name].tobytes(), name
    assert fast.length == N and not np.isnan(fast["sigma"]).any()


class LoadGoesMissing(PointMasses):
    def diagnostics(self):
        values = super().diagnostics()
        if self._k >= 5:
            del values["load"]
            values["other"] = 7.0
        return values


def test_a_mapping_with_other_names_is_recorded_by_name():
    trace = run(LoadGoesMissing())
    assert trace["load"][:5].tolist() == [1.5, 2.5, 3.5, 4.5, 5.5] and np.isnan(trace["load"][5:]).all()
    assert np.isnan(trace["other"][:5]).all() and (trace["other"][5:] == 7.0).all()
    assert trace.length == N
