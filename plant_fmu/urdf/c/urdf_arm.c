/* Physics of any serial arm of revolute and prismatic joints a URDF describes, read at instantiation
 * from resources/arm.txt (written by plant_fmu/urdf/arm_file.py):
 *     M(q) qddot + C(q, qdot) qdot + G(q) = tau + tau_ext + tau_d(t) - damping qdot - friction(qdot)
 * with reflected rotor inertias (armature) on M's diagonal, Coulomb friction smoothed as
 * friction tanh(qdot / friction_velocity), gravity g along world -z, disturbance torques as sums of
 * sinusoids per joint, and a point-mass payload at the flange (the last joint's frame) from t_load.
 * qddot comes from Featherstone's articulated-body algorithm (RBDA, 2008, table 7.1), O(n). */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"
#include "spatial.h"

#define N_SINUSOIDS 4
#define DISTURBANCE_TERMS (1 + 3 * N_SINUSOIDS) /* offset, then amp, omega, phase per sinusoid */
_Static_assert(VR_d2_offset == VR_d1_offset + DISTURBANCE_TERMS, "a joint's disturbance terms must be consecutive");
_Static_assert(VR_q12 == VR_q1 + MAX_JOINTS - 1, "the joints' values of a signal must be consecutive");

#define VJ(name, j) (comp->data.value[VR_##name##1 + (j)]) /* joint j's (0-based) value of q1..q12 etc. */

/* Each body's frame is its URDF joint frame turned so that the joint axis is its z axis (a constant
 * rotation, chosen at load): a joint's motion subspace is then a unit vector, and its rotation one
 * about z. qddot, the only output of the dynamics, does not depend on the bodies' frames. */
typedef struct {
    int n;
    bool prismatic[MAX_JOINTS];
    double F[MAX_JOINTS][9]; /* rotation from the previous body's frame to this one's at q = 0 */
    double origin[MAX_JOINTS][3]; /* this body's origin in the previous body's frame at q = 0 */
    double inertia[MAX_JOINTS][36]; /* spatial inertia about the body's origin, body coordinates */
    double flange_turn[9]; /* the last body's URDF link frame to its frame here: for the payload */
    double armature[MAX_JOINTS], damping[MAX_JOINTS], friction[MAX_JOINTS];
    double lower[MAX_JOINTS], upper[MAX_JOINTS]; /* position limits; -inf / inf where the URDF has none */
} Arm;

#define ARM ((const Arm *)comp->model)
#define NUMBERS_PER_JOINT 30 /* after the joint type: see arm_file.py */

/* A rotation (row-major) whose third column is the unit vector a: the identity for a = z. */
static void turn_z_to(const double a[3], double Ra[9]) {
    const double h[3] = {fabs(a[0]) < 0.9 ? 1.0 : 0.0, fabs(a[0]) < 0.9 ? 0.0 : 1.0, 0.0};
    const double ha = h[0] * a[0] + h[1] * a[1];
    double x[3] = {h[0] - ha * a[0], h[1] - ha * a[1], h[2] - ha * a[2]}, y[3];
    const double norm = sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
    for (int i = 0; i < 3; i++) x[i] /= norm;
    cross3(a, x, y);
    for (int i = 0; i < 3; i++) {
        Ra[3 * i] = x[i];
        Ra[3 * i + 1] = y[i];
        Ra[3 * i + 2] = a[i];
    }
}

/* A joint's line as read: the URDF's frames. */
typedef struct {
    double E0[9], p0[3], axis[3], inertia[36];
} JointLine;

/* One joint's line: R|P, origin rotation (9), origin (3), axis (3), mass, com (3), inertia about the
 * com (ixx ixy ixz iyy iyz izz), armature, damping, friction, lower, upper. */
static const char *read_joint(char *line, Arm *arm, int j, JointLine *joint) {
    char *p = line;
    while (*p == ' ') p++;
    if (*p != 'R' && *p != 'P') return "a joint line starts with R (revolute) or P (prismatic)";
    arm->prismatic[j] = *p == 'P';
    p++;
    double v[NUMBERS_PER_JOINT];
    for (int k = 0; k < NUMBERS_PER_JOINT; k++) {
        char *end;
        errno = 0;
        v[k] = strtod(p, &end);
        if (end == p || errno == ERANGE) return "a joint line has 30 numbers after its type";
        p = end;
    }
    memcpy(joint->E0, v, sizeof joint->E0);
    memcpy(joint->p0, v + 9, sizeof joint->p0);
    memcpy(joint->axis, v + 12, sizeof joint->axis);
    const double mass = v[15], *com = v + 16, *I = v + 19;
    const double Ic[9] = {I[0], I[1], I[2], I[1], I[3], I[4], I[2], I[4], I[5]};
    memset(joint->inertia, 0, sizeof joint->inertia);
    add_body_inertia(mass, com, Ic, joint->inertia);
    arm->armature[j] = v[25];
    arm->damping[j] = v[26];
    arm->friction[j] = v[27];
    arm->lower[j] = v[28];
    arm->upper[j] = v[29];
    return NULL;
}

/* The arm in the turned frames (see Arm) from its joints' lines. With Ra the turn of a body's URDF
 * frame (x_urdf = Ra x): F = (Ra_prev^T E0 Ra)^T, origin = Ra_prev^T p0, inertia = Ra^T I Ra blockwise. */
static void turn_frames(Arm *arm, const JointLine joints[]) {
    double Ra_prev[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1}; /* the base keeps the URDF's root frame: gravity is along its -z */
    for (int j = 0; j < arm->n; j++) {
        const JointLine *joint = &joints[j];
        double Ra[9], E0Ra[9], G[9];
        turn_z_to(joint->axis, Ra);
        mat3_mul(joint->E0, Ra, E0Ra);
        mat3t_mul(Ra_prev, E0Ra, G);
        for (int i = 0; i < 3; i++)
            for (int k = 0; k < 3; k++) arm->F[j][3 * i + k] = G[3 * k + i];
        mat3t_vec(Ra_prev, joint->p0, arm->origin[j]);
        for (int bi = 0; bi < 6; bi += 3)
            for (int bk = 0; bk < 6; bk += 3) {
                double block[9], T[9], turned[9];
                for (int i = 0; i < 3; i++)
                    for (int k = 0; k < 3; k++) block[3 * i + k] = joint->inertia[6 * (bi + i) + bk + k];
                mat3_mul(block, Ra, T);
                mat3t_mul(Ra, T, turned);
                for (int i = 0; i < 3; i++)
                    for (int k = 0; k < 3; k++) arm->inertia[j][6 * (bi + i) + bk + k] = turned[3 * i + k];
            }
        memcpy(Ra_prev, Ra, sizeof Ra);
    }
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++) arm->flange_turn[3 * i + k] = Ra_prev[3 * k + i];
}

/* The next line that is neither blank nor a # comment, or NULL at the end. */
static char *next_line(FILE *file, char *line, size_t size) {
    while (fgets(line, (int)size, file)) {
        const char *p = line;
        while (*p == ' ' || *p == '\t') p++;
        if (*p != '#' && *p != '\n' && *p != '\0') return line;
    }
    return NULL;
}

bool model_load(ModelInstance *comp, const char *resource_dir) {
    if (!resource_dir) {
        core_log(comp, STATUS_ERROR, "logStatusError", "no resources folder given: the arm is in resources/" ARM_FILE);
        return false;
    }
    char path[4096];
    const size_t length = strlen(resource_dir);
    const bool separator = length > 0 && (resource_dir[length - 1] == '/' || resource_dir[length - 1] == '\\');
    snprintf(path, sizeof path, "%s%s%s", resource_dir, separator ? "" : "/", ARM_FILE);
    FILE *file = fopen(path, "r");
    if (!file) {
        core_log(comp, STATUS_ERROR, "logStatusError", "%s: cannot open the arm file", path);
        return false;
    }
    Arm *arm = calloc(1, sizeof *arm);
    char line[4096];
    const char *problem = NULL;
    int version = 0;
    if (!arm) problem = "out of memory";
    else if (!next_line(file, line, sizeof line) || sscanf(line, "sofntsm-urdf-arm %d %d", &version, &arm->n) != 2
             || version != 1)
        problem = "the first line must be: sofntsm-urdf-arm 1 <joint count>";
    else if (arm->n < 1 || arm->n > MAX_JOINTS)
        problem = "the joint count must be 1..12";
    JointLine joints[MAX_JOINTS];
    for (int j = 0; !problem && j < arm->n; j++)
        problem = next_line(file, line, sizeof line) ? read_joint(line, arm, j, &joints[j]) : "fewer joint lines than joints";
    fclose(file);
    if (problem) {
        core_log(comp, STATUS_ERROR, "logStatusError", "%s: %s", path, problem);
        free(arm);
        return false;
    }
    turn_frames(arm, joints);
    comp->model = arm;
    return true;
}

void model_unload(ModelInstance *comp) {
    free(comp->model);
    comp->model = NULL;
}

size_t model_array_size(const ModelInstance *comp, unsigned int vr) {
    switch (vr) {
    case VR_q1: case VR_qdot1: case VR_qddot1: case VR_tau1: case VR_tau_ext1: case VR_tau_d1:
        return (size_t)ARM->n;
    default:
        return 1;
    }
}

size_t model_continuous_states(const ModelInstance *comp, size_t index[N_STATES]) {
    const size_t n = (size_t)ARM->n;
    for (size_t j = 0; j < n; j++) {
        index[j] = j;                  /* q */
        index[n + j] = MAX_JOINTS + j; /* qdot */
    }
    return 2 * n;
}

/* joint (0-based) of a per-joint variable whose joints' values start at first, or -1 */
static int joint_of(ValueReference vr, ValueReference first, int stride) {
    const int k = (int)vr - (int)first;
    return k >= 0 && k < MAX_JOINTS * stride ? k / stride : -1;
}

const char *model_check(const ModelInstance *comp, ValueReference vr, double value) {
    const Arm *arm = ARM;
    switch (vr) {
    case VR_n_joints:
        return value == arm->n ? NULL : "must be the joint count of the arm the FMU was built from";
    case VR_max_step: case VR_friction_velocity:
        return value > 0.0 ? NULL : "must be > 0";
    case VR_g: case VR_payload_mass:
        return value >= 0.0 ? NULL : "must be >= 0";
    case VR_load_change:
        return (value == 0.0 || value == 1.0) ? NULL : "must be a Boolean";
    default:
        break;
    }
    int j = joint_of(vr, VR_q1_start, 1);
    if (j >= 0) {
        if (j >= arm->n) return "names a joint the arm does not have";
        return (value >= arm->lower[j] && value <= arm->upper[j]) ? NULL
                                                                   : "must be within the joint's <limit lower upper>";
    }
    if ((j = joint_of(vr, VR_qdot1_start, 1)) >= 0 || (j = joint_of(vr, VR_d1_offset, DISTURBANCE_TERMS)) >= 0)
        return j < arm->n ? NULL : "names a joint the arm does not have";
    return NULL;
}

static double sinusoid_sum(double t, const double terms[DISTURBANCE_TERMS]) {
    double sum = terms[0];
    for (int k = 0; k < N_SINUSOIDS; k++) {
        const double *term = &terms[1 + 3 * k];
        if (term[0] != 0.0) sum += term[0] * sin(term[1] * t + term[2]); /* unused terms cost no sin() */
    }
    return sum;
}

void model_time_terms(const ModelInstance *comp, double t, double tau_d[N_TIME_TERMS]) {
    for (int j = 0; j < ARM->n; j++) tau_d[j] = sinusoid_sum(t, &comp->data.value[VR_d1_offset + j * DISTURBANCE_TERMS]);
}

/* Featherstone's articulated-body algorithm: joint accelerations for joint forces tau. In the turned
 * frames joint j moves along (prismatic) or about (revolute) its body's z axis: its motion subspace is
 * the unit vector e_k, k = 5 or 2, so IA S is column k of IA and S^T f is f[k]. */
static void articulated_body(const ModelInstance *comp, const double q[], const double qd[], const double tau[],
                             double qdd[]) {
    const Arm *arm = ARM;
    const int n = arm->n;
    double E[MAX_JOINTS][9], r[MAX_JOINTS][3], v[MAX_JOINTS][6], c[MAX_JOINTS][6];
    double IA[MAX_JOINTS][36], pA[MAX_JOINTS][6], U[MAX_JOINTS][6], D_inv[MAX_JOINTS], u[MAX_JOINTS];
    /* the last body's inertia: with the payload once it is picked up */
    const double *I_last = arm->inertia[n - 1];
    if (comp->data.load_active && V(payload_mass) > 0.0) {
        const double com_flange[3] = {V(payload_com_x), V(payload_com_y), V(payload_com_z)}, point[9] = {0};
        double com[3];
        mat3_vec(arm->flange_turn, com_flange, com);
        memcpy(IA[n - 1], I_last, sizeof IA[n - 1]);
        add_body_inertia(V(payload_mass), com, point, IA[n - 1]);
        I_last = IA[n - 1];
    }
    for (int j = 0; j < n; j++) { /* the joints' transforms first: independent of each other */
        const double *F = arm->F[j];
        if (arm->prismatic[j]) {
            memcpy(E[j], F, sizeof E[j]);
            for (int i = 0; i < 3; i++) r[j][i] = arm->origin[j][i] + F[6 + i] * q[j]; /* along z: F's last row */
        } else {
            /* E = Rz(q)^T F */
            const double s = sin(q[j]), co = cos(q[j]);
            for (int i = 0; i < 3; i++) {
                E[j][i] = co * F[i] + s * F[3 + i];
                E[j][3 + i] = co * F[3 + i] - s * F[i];
                E[j][6 + i] = F[6 + i];
                r[j][i] = arm->origin[j][i];
            }
        }
    }
    for (int j = 0; j < n; j++) {
        const int k = arm->prismatic[j] ? 5 : 2;
        if (j == 0) memset(v[j], 0, sizeof v[j]);
        else motion_to_child(E[j], r[j], v[j - 1], v[j]);
        v[j][k] += qd[j];
        /* c = v x (e_k qd): e_2 rotates the angular and linear velocity, e_5 the angular one into the linear part */
        const double *w = v[j], *lin = v[j] + 3, *turned = k == 2 ? lin : w;
        c[j][0] = k == 2 ? w[1] * qd[j] : 0.0;
        c[j][1] = k == 2 ? -w[0] * qd[j] : 0.0;
        c[j][2] = 0.0;
        c[j][3] = turned[1] * qd[j];
        c[j][4] = -turned[0] * qd[j];
        c[j][5] = 0.0;
    }
    for (int j = 0; j < n; j++) { /* the bodies' velocity-product forces: independent of each other */
        double Iv[6];
        sym6_vec(j == n - 1 ? I_last : arm->inertia[j], v[j], Iv);
        cross_force(v[j], Iv, pA[j]);
    }
    /* IA[j] of a body with a child is its own inertia plus what the child passes on to it */
    for (int j = n - 1; j >= 0; j--) {
        const int k = arm->prismatic[j] ? 5 : 2;
        const double *I = j == n - 1 ? I_last : IA[j];
        for (int i = 0; i < 6; i++) U[j][i] = I[6 * i + k];
        D_inv[j] = 1.0 / (U[j][k] + arm->armature[j]);
        u[j] = tau[j] - pA[j][k];
        if (j == 0) continue;
        /* the articulated inertia less the joint's part, Ia = I - U U^T / D, passes on Ia c + U u / D */
        double W[6], Ic[6], pa[6], pa_parent[6];
        for (int i = 0; i < 6; i++) W[i] = U[j][i] * D_inv[j];
        sym6_vec_c(I, c[j], Ic);
        double Wc = 0.0;
        for (int i = 0; i < 6; i++) Wc += W[i] * c[j][i];
        for (int i = 0; i < 6; i++) pa[i] = pA[j][i] + (Ic[i] - U[j][i] * Wc) + W[i] * u[j];
        articulated_to_parent(E[j], r[j], I, U[j], W, arm->inertia[j - 1], IA[j - 1]);
        force_to_parent(E[j], r[j], pa, pa_parent);
        for (int i = 0; i < 6; i++) pA[j - 1][i] += pa_parent[i];
    }
    /* the base accelerates upwards at g: gravity on every body without a force term */
    double a_parent[6] = {0, 0, 0, 0, 0, V(g)}, a[6];
    for (int j = 0; j < n; j++) {
        motion_to_child(E[j], r[j], a_parent, a);
        double Ua = 0.0;
        for (int i = 0; i < 6; i++) {
            a[i] += c[j][i];
            Ua += U[j][i] * a[i];
        }
        qdd[j] = (u[j] - Ua) * D_inv[j];
        a[arm->prismatic[j] ? 5 : 2] += qdd[j];
        memcpy(a_parent, a, sizeof a);
    }
}

void model_derivatives(const ModelInstance *comp, const double tau_d[N_TIME_TERMS], const double x[N_STATES],
                       double dx[N_STATES]) {
    const Arm *arm = ARM;
    const double *q = x, *qd = x + MAX_JOINTS;
    double tau[MAX_JOINTS];
    for (int j = 0; j < arm->n; j++) {
        const double friction = arm->friction[j] != 0.0 ? arm->friction[j] * tanh(qd[j] / V(friction_velocity)) : 0.0;
        tau[j] = VJ(tau, j) + VJ(tau_ext, j) + tau_d[j] - arm->damping[j] * qd[j] - friction;
    }
    memset(dx, 0, N_STATES * sizeof *dx); /* joints beyond the arm's stay at rest */
    memcpy(dx, qd, (size_t)arm->n * sizeof *dx);
    articulated_body(comp, q, qd, tau, dx + MAX_JOINTS);
}

void model_initialize(ModelInstance *comp) {
    V(n_joints) = ARM->n;
    for (int j = 0; j < MAX_JOINTS; j++) {
        comp->data.x[j] = comp->data.value[VR_q1_start + j];
        comp->data.x[MAX_JOINTS + j] = comp->data.value[VR_qdot1_start + j];
    }
}

double model_next_event(const ModelInstance *comp, double t) {
    (void)t; /* one event at most, and it is pending until handled */
    return (V(load_change) != 0.0 && !comp->data.load_active) ? V(t_load) : INFINITY;
}

void model_handle_event(ModelInstance *comp, double t) {
    core_log(comp, STATUS_OK, "logEvents", "t = %g s: load change, payload %g kg at (%g, %g, %g) m of the flange", t,
             V(payload_mass), V(payload_com_x), V(payload_com_y), V(payload_com_z));
    comp->data.load_active = true;
}

void model_update_outputs(ModelInstance *comp, double t) {
    double dx[N_STATES], tau_d[N_TIME_TERMS];
    model_time_terms(comp, t, tau_d);
    model_derivatives(comp, tau_d, comp->data.x, dx);
    for (int j = 0; j < ARM->n; j++) {
        VJ(q, j) = comp->data.x[j];
        VJ(qdot, j) = comp->data.x[MAX_JOINTS + j];
        VJ(qddot, j) = dx[MAX_JOINTS + j];
        VJ(tau_d, j) = tau_d[j];
    }
    V(payload_mass_actual) = comp->data.load_active ? V(payload_mass) : 0.0;
}
