"""Any fixed-base serial chain described by a URDF, with Pinocchio doing the dynamics.

Rotor inertias reflected through the drives (Pinocchio's "armature") are not part of
URDF; they are read from the transmission elements in Drake's notation,

    <transmission> <joint name="j"/> <actuator> <drake:rotor_inertia value="I"/>
                                               <drake:gear_ratio value="N"/> </actuator>

(xmlns:drake="http://drake.mit.edu"), as armature I * N^2 kg m^2 on joint j.
"""

from __future__ import annotations

import xml.etree.ElementTree as ElementTree
from pathlib import Path

import numpy as np

_DRAKE = "{http://drake.mit.edu}"


def _import_pinocchio():
    try:
        import pinocchio
    except ImportError as error:
        raise ImportError(
            "UrdfModel needs Pinocchio; install the urdf extra: pip install sofntsm-hil[urdf]"
        ) from error
    return pinocchio


def reflected_rotor_inertias(urdf_path: str | Path) -> dict[str, float]:
    """Joint name -> rotor inertia * gear_ratio^2 (kg m^2) from the URDF's transmissions."""
    inertias: dict[str, float] = {}
    for transmission in ElementTree.parse(urdf_path).getroot().iter("transmission"):
        joint = transmission.find("joint")
        actuator = transmission.find("actuator")
        if joint is None or actuator is None:
            continue
        rotor = actuator.find(_DRAKE + "rotor_inertia")
        if rotor is None:
            continue
        ratio = actuator.find(_DRAKE + "gear_ratio")
        gear_ratio = 1.0 if ratio is None else float(ratio.get("value"))
        inertias[joint.get("name")] = float(rotor.get("value")) * gear_ratio**2
    return inertias


class UrdfModel:
    """RobotModel of the URDF at ``path``; joints in Pinocchio's order (model.names[1:])."""

    def __init__(self, path: str | Path):
        pin = _import_pinocchio()
        self._pin = pin
        self.path = Path(path)
        self._model = pin.buildModelFromUrdf(str(self.path))
        if self._model.nq != self._model.nv:
            raise ValueError(
                f"{self.path}: nq = {self._model.nq} != nv = {self._model.nv}; only joints "
                "with one coordinate per velocity (revolute or prismatic, not continuous) "
                "are supported"
            )
        self.n_joints: int = self._model.nv
        self.joint_names: tuple[str, ...] = tuple(self._model.names[1:])
        armature = np.zeros(self.n_joints)
        for name, inertia in reflected_rotor_inertias(self.path).items():
            joint_id = self._model.getJointId(name)
            if joint_id >= self._model.njoints:
                raise ValueError(f"{self.path}: transmission names unknown joint {name!r}")
            armature[self._model.joints[joint_id].idx_v] = inertia
        self._model.armature = armature
        self._data = self._model.createData()
        self._zero = np.zeros(self.n_joints)
        self._lower = np.tril_indices(self.n_joints, -1)

    def __reduce__(self):
        # Pickled as its file (a pinocchio.Data and the module do not pickle): what a process
        # writing a trace needs to draw the arm.
        return type(self), (self.path.resolve(),)

    @property
    def pinocchio_model(self):
        """The pinocchio.Model, armature included (do not modify)."""
        return self._model

    def M(self, q: np.ndarray) -> np.ndarray:
        inertia = self._pin.crba(self._model, self._data, q).copy()
        inertia[self._lower] = inertia.T[self._lower]  # crba fills only the upper triangle
        return inertia

    def C(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        return self._pin.computeCoriolisMatrix(self._model, self._data, q, qdot).copy()

    def G(self, q: np.ndarray) -> np.ndarray:
        return self._pin.computeGeneralizedGravity(self._model, self._data, q).copy()

    def h(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        return self._pin.nonLinearEffects(self._model, self._data, q, qdot).copy()

    def M_dot(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        # Pinocchio's C is built so that dM/dt = C + C^T (armature is constant).
        coriolis = self._pin.computeCoriolisMatrix(self._model, self._data, q, qdot)
        return coriolis + coriolis.T

    def h_dot(self, q: np.ndarray, qdot: np.ndarray, qddot: np.ndarray) -> np.ndarray:
        # rnea(q, q', 0) = C q' + G, so its partial derivatives at zero acceleration are
        # those of h: dh/dt = dh/dq q' + dh/dq' q''.
        dh_dq, dh_dqdot, _ = self._pin.computeRNEADerivatives(
            self._model, self._data, q, qdot, self._zero
        )
        return dh_dq @ qdot + dh_dqdot @ qddot

    def dynamics_terms(
        self, q: np.ndarray, qdot: np.ndarray, qddot: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """M, h, dM/dt, dh/dt (controller.model.DynamicsTerms) from one pass, computeRNEADerivatives
        at zero acceleration: it leaves rnea(q, q', 0) = h in data.tau, d tau/d q'' = M in data.M
        (symmetric: the Python binding fills the lower triangle) and the partial derivatives of h.
        (C q')_i = c_ijk q'_j q'_k is a quadratic form in q', so d h/d q' = 2 C with C of the
        Christoffel symbols, and dM/dt = C + C^T is the symmetric part of d h/d q'.
        M and h are views of this model's pinocchio.Data: the next call on this model (any method)
        overwrites them; copy them to keep them. M is factorised for solve_inertia."""
        dh_dq, dh_dqdot, inertia = self._pin.computeRNEADerivatives(
            self._model, self._data, q, qdot, self._zero
        )
        self._pin.cholesky.decompose(self._model, self._data)
        inertia_rate = dh_dqdot + dh_dqdot.T
        inertia_rate *= 0.5
        h_rate = dh_dq.dot(qdot) + dh_dqdot.dot(qddot)  # .dot: less call overhead than @
        return inertia, self._data.tau, inertia_rate, h_rate

    def solve_inertia(self, rhs: np.ndarray) -> np.ndarray:
        """M^-1 rhs with the M of the last dynamics_terms call, by Pinocchio's Cholesky factors of
        it (the chain's sparsity used; data.U, data.D, which no other method here writes)."""
        return self._pin.cholesky.solve(self._model, self._data, rhs)

    def joint_positions(self, q: np.ndarray) -> np.ndarray:
        """Joint origins 1..n (Pinocchio's placements oMi) and the flange for q (n,) or samples
        (m, n), m, world frame: (n + 1, 3) or (m, n + 1, 3). URDF gives no link its length: the
        flange is taken where the last link's mass sits (its centre of mass; the payload of a
        point-mass arm)."""
        q = np.asarray(q, dtype=float)
        samples = q.reshape(-1, self.n_joints)
        points = np.empty((len(samples), self.n_joints + 1, 3))
        flange = self._model.inertias[self.n_joints].lever
        for k, qk in enumerate(samples):
            self._pin.forwardKinematics(self._model, self._data, qk)
            for j in range(1, self.n_joints + 1):
                points[k, j - 1] = self._data.oMi[j].translation
            points[k, -1] = self._data.oMi[self.n_joints].act(flange)
        return points.reshape(q.shape[:-1] + (self.n_joints + 1, 3))
