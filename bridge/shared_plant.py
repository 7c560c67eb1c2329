"""One plant FMU behind the virtual drives of several buses: each bus's drives get a view of it
(reset, step, take_messages, as a PlantFmu) and of the measurement stage, for their own joints.

The plant steps once per period, when every bus's drives have asked for that step with their
joints' torques (a barrier: the buses are in step); a view asking first waits for the others, up
to wait_s, and a bus that never comes fails the plant for every bus (PlantError: their drives
fault, their masters stop the run), so no bus runs on against a plant that no longer moves. The
measurement stage runs once per sampling instant on the whole arm, as the direct loop runs it (its
noise drawn per joint and period), each view handing out its joints' part.

Nothing here knows a drive protocol: a view is what any protocol's virtual drives take as plant.
The drives of different buses must call their views from different threads (bridge.multibus reads
the buses concurrently), since a view waits in step() for the others."""

from __future__ import annotations

import threading
from collections.abc import Sequence

import numpy as np

from core.measurement import MeasurementStage
from plant_fmu.plant import PlantError, PlantFmu, PlantState

# how long one bus's step waits for the other buses' (wall clock): a bus that fails says so at once,
# this is for one that hangs, and long enough for a loaded machine (2 s failed a lockstep test at load 14)
DEFAULT_WAIT_S = 10.0


class SharedPlant:
    """plant: parameters set; groups: per bus, its joints' indices in the arm's order (together,
    every joint once). names: the buses' names, for messages."""

    def __init__(self, plant: PlantFmu, measurement: MeasurementStage, groups: Sequence[Sequence[int]],
                 names: Sequence[str], wait_s: float = DEFAULT_WAIT_S):
        self.plant, self.measurement, self.wait_s = plant, measurement, wait_s
        self.groups = [np.asarray(g, dtype=int) for g in groups]
        self.names = list(names)
        self.n_joints = plant.n_joints
        self.state: PlantState | None = None  # the whole arm's, at the last reset or step
        self._cond = threading.Condition()
        self._reset_by: set[int] = set()  # buses whose drives reset in this session
        self._torques: dict[int, np.ndarray] = {}  # bus -> its joints' torques for the step asked
        self._asked: tuple[float, float] | None = None  # (t, dt) of the step being gathered
        self._generation = 0  # steps done (and resets): a waiting view's step is done when it moves
        self._failed: str | None = None
        self._measured: tuple[int, np.ndarray, np.ndarray] | None = None  # (generation, q, qdot), whole arm

    def view(self, bus: int) -> "PlantView":
        return PlantView(self, bus)

    def measurement_view(self, bus: int) -> "MeasurementView":
        return MeasurementView(self, bus)

    def fail(self, reason: str) -> None:
        """No more steps for any bus (e.g. a bus stopped its run): waiting views give up at once."""
        with self._cond:
            self._failed = self._failed or reason
            self._cond.notify_all()

    def take_messages(self) -> list:
        return self.plant.take_messages()

    # --- what the views call -------------------------------------------------------------------
    def _reset(self, bus: int, start_time: float) -> PlantState:
        """The first bus of a session resets the plant; the others, at the same start time, join it."""
        with self._cond:
            if bus in self._reset_by or not self._reset_by:  # a new session
                self._reset_by = {bus}
                self._torques.clear()
                self._asked, self._failed, self._measured = None, None, None
                self.state = self.plant.reset(start_time)
                self.measurement.reset()
                self._generation += 1
                self._cond.notify_all()
            else:
                if self.state is None or self.state.t != start_time:
                    raise PlantError(f"{self.names[bus]}: reset at t = {start_time} s, the other buses' at "
                                     f"{None if self.state is None else self.state.t} s: the buses are not in step")
                self._reset_by.add(bus)
            return self.state

    def _step(self, bus: int, t: float, dt: float, tau: np.ndarray) -> PlantState:
        with self._cond:
            if self._failed is not None:
                raise PlantError(self._failed)
            if self._asked is None:
                self._asked = (t, dt)
            elif self._asked != (t, dt):
                self._fail_locked(f"{self.names[bus]} asked for the step from t = {t} s over {dt} s, the other "
                                  f"buses for t = {self._asked[0]} s over {self._asked[1]} s: the buses are not in step")
            if bus in self._torques:
                self._fail_locked(f"{self.names[bus]} asked twice for the step from t = {t} s")
            self._torques[bus] = np.asarray(tau, dtype=float)
            generation = self._generation
            if len(self._torques) == len(self.groups):
                full = np.zeros(self.n_joints)
                for b, torques in self._torques.items():
                    full[self.groups[b]] = torques
                self._torques.clear()
                self._asked = None
                try:
                    self.state = self.plant.step(t, dt, full)
                except PlantError as error:
                    self._fail_locked(str(error))
                self._generation += 1
                self._cond.notify_all()
            elif not self._cond.wait_for(lambda: self._generation != generation or self._failed is not None,
                                         self.wait_s):
                waiting = [self.names[b] for b in range(len(self.groups)) if b not in self._torques]
                self._fail_locked(f"{', '.join(waiting)} did not step from t = {t} s within {self.wait_s:g} s "
                                  f"of {self.names[bus]}: the plant stops for every bus")
            elif self._generation == generation:  # woken by a failure, not by the step
                raise PlantError(self._failed)
            return self.state

    def _fail_locked(self, reason: str) -> None:
        self._failed = self._failed or reason
        self._cond.notify_all()
        raise PlantError(self._failed)

    def _measure(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The whole arm's measured state at t, the plant's latest (the measurement stage once per
        step: every bus samples the same instant, t as its drives reckon it)."""
        with self._cond:
            if self._measured is None or self._measured[0] != self._generation:
                state = self.state
                if state is None:
                    raise PlantError(f"the measurement at t = {t} s before the plant was reset")
                q, qdot = self.measurement(t, state.q, state.qdot)
                self._measured = (self._generation, np.asarray(q), np.asarray(qdot))
            return self._measured[1], self._measured[2]


def _part(state: PlantState, joints: np.ndarray) -> PlantState:
    return PlantState(state.t, state.q[joints], state.qdot[joints], state.qddot[joints], state.tau_d[joints],
                      state.extras)


class PlantView:
    """What one bus's virtual drives take as their PlantFmu: its joints of the shared plant."""

    def __init__(self, shared: SharedPlant, bus: int):
        self.shared, self.bus = shared, bus
        self.joints = shared.groups[bus]
        self.n_joints = len(self.joints)

    def reset(self, start_time: float = 0.0) -> PlantState:
        return _part(self.shared._reset(self.bus, start_time), self.joints)

    def step(self, t: float, dt: float, tau, tau_ext=None) -> PlantState:
        if tau_ext is not None:
            raise PlantError("external torques are not shared across buses")
        return _part(self.shared._step(self.bus, t, dt, tau), self.joints)

    def take_messages(self) -> list:
        """None here: the plant's messages are the composition's (SharedPlant.take_messages), once."""
        return []


class MeasurementView:
    """One bus's part of the measurement stage, run once per instant on the whole arm."""

    def __init__(self, shared: SharedPlant, bus: int):
        self.shared, self.joints = shared, shared.groups[bus]

    def reset(self) -> None:
        """The shared plant's reset resets the stage, once per session."""

    def __call__(self, t: float, q, qdot) -> tuple[np.ndarray, np.ndarray]:
        full_q, full_qdot = self.shared._measure(t)
        return full_q[self.joints], full_qdot[self.joints]
