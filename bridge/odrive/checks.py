"""The master's watchdogs and plausibility checks, each a SafeStop naming the joint: heartbeats
(lost, an axis error, a state other than CLOSED_LOOP_CONTROL) and the encoder estimates of each
period (non-finite float32, beyond the joint's position or velocity limit, or a position step
the velocities do not explain: |q_k - q_k-1 - dt (v_k + v_k-1) / 2| > max_position_mismatch_rad).

A part of OdriveMaster (bridge.odrive.master): its state is the master's."""

from __future__ import annotations

import math
import time

import numpy as np

from bridge.odrive import cansimple as cs
from core.hardware import SafeStop


class EstimateChecks:
    def _reset_checks(self) -> None:
        self._previous: tuple[list[float], list[float]] | None = None  # (q rad, qdot rad/s) of the last period
        self._heartbeat_checked = 0.0

    def _check_heartbeats(self, t: float) -> None:
        now = time.monotonic()
        if now - self._heartbeat_checked < 0.002:
            return  # heartbeats come every few ms at most: a check per 2 ms of wall clock is plenty
        self._heartbeat_checked = now
        for j in range(self.n_joints):
            age = now - max(self._heartbeat_at[j], self._cyclic_start)
            if age > self._heartbeat_timeout_s:
                raise SafeStop(f"t = {t:.6f} s: heartbeat of {self._who(j)} lost: none for {age * 1e3:.0f} ms "
                               f"(timeout {self._heartbeat_timeout_s * 1e3:g} ms)")
            if self._axis_error[j] != cs.ERROR_NONE:
                raise SafeStop(f"t = {t:.6f} s: {self._who(j)} reports axis error "
                               f"{cs.error_text(self._axis_error[j])} (state {cs.state_text(self._axis_state[j])})")
            if self._axis_state[j] != cs.AXIS_STATE_CLOSED_LOOP_CONTROL:
                raise SafeStop(f"t = {t:.6f} s: {self._who(j)} left closed loop: its heartbeat reports "
                               f"{cs.state_text(self._axis_state[j])}")

    def _check_estimates(self, t: float, q: np.ndarray, qdot: np.ndarray) -> None:
        # plain floats: numpy's per-call cost on a handful of joints was most of this check's time
        qs, vs = q.tolist(), qdot.tolist()
        isfinite = math.isfinite
        for j, (joint, turns, turns_s, x, v) in enumerate(zip(self.config.joints, self._turns, self._turns_s, qs, vs)):
            if not (isfinite(turns) and isfinite(turns_s)):
                raise SafeStop(f"t = {t:.6f} s: {self._who(j)} sent a non-finite encoder estimate "
                               f"({turns!r} turns, {turns_s!r} turns/s)")
            if abs(x) > joint.position_limit_rad:
                raise SafeStop(f"t = {t:.6f} s: {self._who(j)} estimate {x:.6g} rad is beyond its position "
                               f"limit +-{joint.position_limit_rad:g} rad")
            if abs(v) > joint.velocity_limit_rad_s:
                raise SafeStop(f"t = {t:.6f} s: {self._who(j)} estimate {v:.6g} rad/s is beyond its "
                               f"velocity limit +-{joint.velocity_limit_rad_s:g} rad/s")
        previous = self._previous
        if previous is not None:
            half_dt, tolerance = self.period_s / 2, self.config.timing.max_position_mismatch_rad
            for j, (x, v, x0, v0) in enumerate(zip(qs, vs, *previous)):
                mismatch = abs(x - x0 - half_dt * (v + v0))
                if mismatch > tolerance:
                    raise SafeStop(f"t = {t:.6f} s: {self._who(j)} position estimate jumped {x - x0:.6g} rad in "
                                   f"one period, {mismatch:.6g} rad more than its velocities explain "
                                   f"(max_position_mismatch_rad {tolerance:g})")
        self._previous = (qs, vs)
