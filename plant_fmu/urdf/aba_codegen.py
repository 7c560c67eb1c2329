"""The C of one arm's articulated-body algorithm (Featherstone, RBDA 2008, table 7.1), generated at
build time with the arm's constant joint frames, origins, inertias and armatures as literals: the
zeros of a real arm's frames and inertias drop out and every loop is unrolled (tracer.py), which
halves the six-joint plant step against a generic C reading them at run time (bench_plant_step).

Each body's frame is its URDF joint frame turned so that the joint axis is its z axis (a constant
rotation): a joint's motion subspace is then the unit vector e_k (k = 2 revolute, 5 prismatic) and
its rotation one about z. Spatial vectors are [angular; linear], Plücker transforms (E, r) with E
the rotation from parent to child coordinates and r the child's origin in parent coordinates."""

from __future__ import annotations

import numpy as np

from .tracer import Code, Var, literal, total
from .urdf_reader import Arm

FUNCTION = "arm_aba"  # what c/urdf_arm.c calls
# rotation entries this close to 0 or +-1 are rounding (pi/2 in an rpy): snapped, so they fold
_SNAP = 1e-14


def turn_z_to(a: np.ndarray) -> np.ndarray:
    """A rotation whose third column is the unit vector a: the identity for a = z."""
    h = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = h - (h @ a) * a
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(a, x), a])


def _snap(rotation: np.ndarray) -> np.ndarray:
    out = rotation.copy()
    for target in (0.0, 1.0, -1.0):
        out[np.abs(out - target) < _SNAP] = target
    return out


def body_inertia(mass: float, com: np.ndarray, inertia_com: np.ndarray) -> np.ndarray:
    """Spatial inertia about the body's origin: [Ic - m [c]x^2, m [c]x; -m [c]x, m 1]."""
    cx = np.array([[0, -com[2], com[1]], [com[2], 0, -com[0]], [-com[1], com[0], 0]])
    return np.block([[inertia_com - mass * cx @ cx, mass * cx], [-mass * cx, mass * np.eye(3)]])


def turned_frames(arm: Arm):
    """Per joint (F, origin, inertia) in the turned frames, and the flange's turn (the last body's
    URDF link frame to its turned one, for the payload). With Ra the turn of a body's URDF frame:
    F = (Ra_prev^T E0 Ra)^T, origin = Ra_prev^T p0, inertia = Ra^T I Ra blockwise."""
    frames, ra_prev = [], np.eye(3)  # the base keeps the URDF's root frame: gravity along its -z
    for joint in arm.joints:
        ra = _snap(turn_z_to(np.asarray(joint.axis, dtype=float)))
        f = _snap((ra_prev.T @ joint.rotation @ ra).T)
        turn = np.kron(np.eye(2), ra)
        inertia = turn.T @ body_inertia(joint.mass, np.asarray(joint.com), np.asarray(joint.inertia)) @ turn
        frames.append((f, ra_prev.T @ joint.origin, 0.5 * (inertia + inertia.T)))
        ra_prev = ra
    return frames, ra_prev.T


def _plain(matrix) -> list:
    """numpy numbers as Python floats: a numpy scalar would turn arithmetic with a Var into arrays."""
    return np.asarray(matrix, dtype=float).tolist()


def _cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _mat_vec(m, v):
    return [total(m[i][k] * v[k] for k in range(3)) for i in range(3)]


def _mat_t_vec(m, v):
    return [total(m[k][i] * v[k] for k in range(3)) for i in range(3)]


def _motion_to_child(e, r, m):
    """X m: [E w; E (v - r x w)]"""
    rxw = _cross(r, m[:3])
    return _mat_vec(e, m[:3]) + _mat_vec(e, [m[3 + i] - rxw[i] for i in range(3)])


def _force_to_parent(e, r, f):
    """X^T f: [E^T n + r x E^T f; E^T f]"""
    linear = _mat_t_vec(e, f[3:])
    n, rxf = _mat_t_vec(e, f[:3]), _cross(r, linear)
    return [n[i] + rxf[i] for i in range(3)] + linear


def _cross_force(v, f):
    """v x* f"""
    a, b = _cross(v[:3], f[:3]), _cross(v[3:], f[3:])
    return [a[i] + b[i] for i in range(3)] + _cross(v[:3], f[3:])


def _sym_vec(m, v):
    return [total(m[i][k] * v[k] for k in range(6)) for i in range(6)]


def _symmetric(n, entry):
    """An n x n symmetric matrix of entry(i, k) for k >= i, the lower triangle the same values."""
    out = [[0.0] * n for _ in range(n)]
    for i in range(n):
        for k in range(i, n):
            out[i][k] = out[k][i] = entry(i, k)
    return out


def _to_parent(e, r, ia):
    """X^T Ia X for a symmetric 6x6 Ia in child coordinates, X = [E 0; -E [r]x E]: by 3x3 blocks
    [A B; B^T C] of Ia, rotated A' = E^T A E, B' = E^T B E, C' = E^T C E, then shifted to the
    parent's origin: [A' + Y + Y^T - [r]x C' [r]x, B' + [r]x C'; ., C'] with Y = [r]x B'^T."""
    def rotate(block, symmetric):
        t = [[total(block[i][j] * e[j][k] for j in range(3)) for k in range(3)] for i in range(3)]
        entry = lambda i, k: total(e[j][i] * t[j][k] for j in range(3))  # noqa: E731
        return _symmetric(3, entry) if symmetric else [[entry(i, k) for k in range(3)] for i in range(3)]

    a = rotate([row[:3] for row in ia[:3]], True)
    b = rotate([row[3:] for row in ia[:3]], False)
    c = rotate([row[3:] for row in ia[3:]], True)
    columns = lambda m: [[m[i][k] for i in range(3)] for k in range(3)]  # noqa: E731
    rxc = list(zip(*[_cross(r, column) for column in columns(c)]))  # [r]x C', rows
    y = list(zip(*[_cross(r, b[k]) for k in range(3)]))  # column k of B'^T is row k of B'
    b2 = [[b[i][k] + rxc[i][k] for k in range(3)] for i in range(3)]
    rcr = [[-x for x in _cross(r, rxc[i])] for i in range(3)]  # [r]x C' [r]x, symmetric
    top = _symmetric(3, lambda i, k: a[i][k] + y[i][k] + y[k][i] - rcr[i][k])
    return _symmetric(6, lambda i, k: top[i][k] if k < 3 else (b2[i][k - 3] if i < 3 else c[i - 3][k - 3]))


def _add(m, n):
    return _symmetric(6, lambda i, k: m[i][k] + n[i][k])


def aba_function(arm: Arm) -> str:
    """C: static void arm_aba(q, qd, tau, g, payload_mass, payload_com, qdd), the joint accelerations
    for joint forces tau, gravity g (m/s^2, along the base's -z) and a point-mass payload (kg; at
    payload_com, m, in the flange's URDF frame; mass 0 for none)."""
    frames, flange_turn = turned_frames(arm)
    n = len(frames)
    code = Code()
    q, qd, tau = ([code.var(f"{name}[{j}]") for j in range(n)] for name in ("q", "qd", "tau"))
    g, payload_mass = code.var("g"), code.var("payload_mass")
    axis = [5 if joint.prismatic else 2 for joint in arm.joints]

    inertia = [_plain(frame[2]) for frame in frames]
    com = _mat_vec(_plain(flange_turn), [code.var(f"payload_com[{i}]") for i in range(3)])
    cx = [[0.0, -com[2], com[1]], [com[2], 0.0, -com[0]], [-com[1], com[0], 0.0]]
    point = _symmetric(6, lambda i, k: (payload_mass * -total(cx[i][j] * cx[j][k] for j in range(3)) if k < 3 else
                                        (payload_mass * cx[i][k - 3] if i < 3 else
                                         (payload_mass if i == k else 0.0))))
    inertia[-1] = _add(inertia[-1], point)

    # parent to child as two Plücker transforms: the constant one to the joint frame at q = 0 (its
    # zeros and unit entries fold), then the joint's motion, a rotation about z or a shift along it
    steps = []
    for j, (f, origin, _) in enumerate(frames):
        if arm.joints[j].prismatic:
            motion = (_plain(np.eye(3)), [0.0, 0.0, q[j]])
        else:  # Rz(q)^T
            s, c = code.call("sin", q[j]), code.call("cos", q[j])
            motion = ([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]], [0.0, 0.0, 0.0])
        steps.append(((_plain(f), _plain(origin)), motion))

    def to_child(j, m):
        for e, r in steps[j]:
            m = _motion_to_child(e, r, m)
        return m

    def force_to_parent(j, f):
        for e, r in reversed(steps[j]):
            f = _force_to_parent(e, r, f)
        return f

    def inertia_to_parent(j, m):
        for e, r in reversed(steps[j]):
            m = _to_parent(e, r, m)
        return m

    v, vp, pa = [], [], []
    for j in range(n):
        vj = [0.0] * 6 if j == 0 else to_child(j, v[j - 1])
        vj[axis[j]] = vj[axis[j]] + qd[j]
        v.append(vj)
        # c = v x (e_k qd): the velocity product of the joint's motion in the moving body
        w, lin = vj[:3], vj[3:]
        turned = lin if axis[j] == 2 else w
        rotating = axis[j] == 2
        vp.append([w[1] * qd[j] if rotating else 0.0, -w[0] * qd[j] if rotating else 0.0, 0.0,
                   turned[1] * qd[j], -turned[0] * qd[j], 0.0])
        pa.append(_cross_force(vj, _sym_vec(inertia[j], vj)))

    ia, u_vec, d_inv, u = inertia[:], [None] * n, [None] * n, [None] * n
    for j in range(n - 1, -1, -1):
        k = axis[j]
        u_vec[j] = [ia[j][i][k] for i in range(6)]
        d_inv[j] = 1.0 / (u_vec[j][k] + float(arm.joints[j].armature))
        u[j] = tau[j] - pa[j][k]
        if j == 0:
            continue
        w = [x * d_inv[j] for x in u_vec[j]]
        ic, wc = _sym_vec(ia[j], vp[j]), total(w[i] * vp[j][i] for i in range(6))
        passed = [pa[j][i] + (ic[i] - u_vec[j][i] * wc) + w[i] * u[j] for i in range(6)]
        less = _symmetric(6, lambda i, m: ia[j][i][m] - u_vec[j][i] * w[m])
        ia[j - 1] = _add(ia[j - 1], inertia_to_parent(j, less))
        parent = force_to_parent(j, passed)
        pa[j - 1] = [pa[j - 1][i] + parent[i] for i in range(6)]

    a_parent, qdd = [0.0, 0.0, 0.0, 0.0, 0.0, g], []  # the base accelerates upwards at g: gravity
    for j in range(n):
        a = [x + y for x, y in zip(to_child(j, a_parent), vp[j])]
        qdd.append((u[j] - total(u_vec[j][i] * a[i] for i in range(6))) * d_inv[j])
        a[axis[j]] = a[axis[j]] + qdd[j]
        a_parent = a

    body = "\n".join("    " + line for line in code.needed_lines(qdd))
    outputs = [f"    qdd[{j}] = {x.name if isinstance(x, Var) else literal(x)};" for j, x in enumerate(qdd)]
    return (f"/* Generated by plant_fmu/urdf/aba_codegen.py for the arm {arm.name!r}: do not edit. */\n"
            f"#define ABA_JOINTS {n}\n"
            f"static void {FUNCTION}(const double q[], const double qd[], const double tau[], double g,\n"
            f"                    double payload_mass, const double payload_com[3], double qdd[]) {{\n"
            f"{body}\n" + "\n".join(outputs) + "\n}\n")
