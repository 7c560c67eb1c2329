"""The fast nonsingular terminal sliding function lambda(s) of Yi & Zhai, eqs. (9), (11).

Per joint, on plain floats: the laws loop over joints, which for a handful of joints is
cheaper than numpy on tiny arrays.
"""

from __future__ import annotations

from math import copysign

import numpy as np


def sig(x: np.ndarray, r: float) -> np.ndarray:
    """sig^r(x) = sign(x) |x|^r, elementwise."""
    return np.sign(x) * np.abs(x) ** r


class TerminalLambda:
    """lambda(s) of eq. (9) with the sliding variables it depends on, for one joint.

    ratio = q/p in (1/2, 1). Inside the band |s| < mu, sig^(q/p) is replaced by the
    quadratic gamma1 s + gamma2 sign(s) s^2, which removes the singularity of its
    derivative at s = 0; gamma1, gamma2 make lambda C^1 at |s| = mu.
    """

    def __init__(self, ratio: float, mu: float):
        self.ratio = ratio
        self.mu = mu
        self.gamma1 = (2.0 - ratio) * mu ** (ratio - 1.0)
        self.gamma2 = (ratio - 1.0) * mu ** (ratio - 2.0)
        # (ratio, ratio - 1, mu, gamma1, gamma2), unpacked into plain locals per call here and in
        # controller.sofntsm's two-joint law
        self.constants = (ratio, ratio - 1.0, mu, self.gamma1, self.gamma2)

    def evaluate(self, s: float, sdot: float, k1: float, k2: float) -> tuple[float, float, float]:
        """(sigma_bar, lambda(s), lambda_bar(s, sdot)) for one joint with gains k1, k2."""
        ratio, ratio_less_one, mu, gamma1, gamma2 = self.constants
        abs_s = abs(s)
        sig_s = copysign(abs_s**ratio, s)
        sigma_bar = sdot + k1 * s + k2 * sig_s  # sigma_bar_i below (9)
        # Eq. (9) reads sigma_bar_i = 0 and sigma_bar_i != 0 literally: exact equality.
        if abs_s < mu and sigma_bar != 0.0:
            lam = gamma1 * s + gamma2 * copysign(s * s, s)  # (9), 2nd case
            lam_bar = (gamma1 + 2.0 * gamma2 * abs_s) * sdot  # (11), 2nd case
        else:
            lam = sig_s  # (9), 1st case
            # (11), 1st case. At s = 0 this case needs sigma_bar = 0, so sdot = 0 as well
            # and the rate along sigma_bar = 0 is 0; the formula would give inf * 0.
            lam_bar = ratio * abs_s**ratio_less_one * sdot if s != 0.0 else 0.0
        return sigma_bar, lam, lam_bar
