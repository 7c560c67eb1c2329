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

typedef struct {
    int n;
    bool prismatic[MAX_JOINTS];
    double E0[MAX_JOINTS][9]; /* joint frame in its parent body: rotation (row-major) and origin */
    double p0[MAX_JOINTS][3];
    double axis[MAX_JOINTS][3]; /* unit, in the joint frame */
    double inertia[MAX_JOINTS][36]; /* spatial inertia about the body's origin, body coordinates */
    double armature[MAX_JOINTS], damping[MAX_JOINTS], friction[MAX_JOINTS];
    double lower[MAX_JOINTS], upper[MAX_JOINTS]; /* position limits; -inf / inf where the URDF has none */
} Arm;

#define ARM ((const Arm *)comp->model)
#define NUMBERS_PER_JOINT 30 /* after the joint type: see arm_file.py */

/* One joint's line: R|P, origin rotation (9), origin (3), axis (3), mass, com (3), inertia about the
 * com (ixx ixy ixz iyy iyz izz), armature, damping, friction, lower, upper. */
static const char *read_joint(char *line, Arm *arm, int j) {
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
    memcpy(arm->E0[j], v, sizeof arm->E0[j]);
    memcpy(arm->p0[j], v + 9, sizeof arm->p0[j]);
    memcpy(arm->axis[j], v + 12, sizeof arm->axis[j]);
    const double mass = v[15], *com = v + 16, *I = v + 19;
    const double Ic[9] = {I[0], I[1], I[2], I[1], I[3], I[4], I[2], I[4], I[5]};
    memset(arm->inertia[j], 0, sizeof arm->inertia[j]);
    add_body_inertia(mass, com, Ic, arm->inertia[j]);
    arm->armature[j] = v[25];
    arm->damping[j] = v[26];
    arm->friction[j] = v[27];
    arm->lower[j] = v[28];
    arm->upper[j] = v[29];
    return NULL;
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
    for (int j = 0; !problem && j < arm->n; j++)
        problem = next_line(file, line, sizeof line) ? read_joint(line, arm, j) : "fewer joint lines than joints";
    fclose(file);
    if (problem) {
        core_log(comp, STATUS_ERROR, "logStatusError", "%s: %s", path, problem);
        free(arm);
        return false;
    }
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

/* Rotation of body j in its parent (row-major) and its origin there, at joint position q. */
static void joint_pose(const Arm *arm, int j, double q, double R[9], double p[3]) {
    const double *a = arm->axis[j], *E0 = arm->E0[j];
    memcpy(p, arm->p0[j], 3 * sizeof *p);
    if (arm->prismatic[j]) {
        memcpy(R, E0, 9 * sizeof *R);
        double d[3];
        mat3_vec(E0, a, d);
        for (int i = 0; i < 3; i++) p[i] += d[i] * q;
        return;
    }
    /* Rodrigues: Rj = 1 + sin q [a]x + (1 - cos q) [a]x^2, then R = E0 Rj */
    const double s = sin(q), v = 1.0 - cos(q);
    const double Rj[9] = {
        1 + v * (a[0] * a[0] - 1), -s * a[2] + v * a[0] * a[1], s * a[1] + v * a[0] * a[2],
        s * a[2] + v * a[0] * a[1], 1 + v * (a[1] * a[1] - 1), -s * a[0] + v * a[1] * a[2],
        -s * a[1] + v * a[0] * a[2], s * a[0] + v * a[1] * a[2], 1 + v * (a[2] * a[2] - 1),
    };
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++) R[3 * i + k] = E0[3 * i] * Rj[k] + E0[3 * i + 1] * Rj[3 + k] + E0[3 * i + 2] * Rj[6 + k];
}

/* Featherstone's articulated-body algorithm: joint accelerations for joint forces tau. */
static void articulated_body(const ModelInstance *comp, const double q[], const double qd[], const double tau[],
                             double qdd[]) {
    const Arm *arm = ARM;
    const int n = arm->n;
    double E[MAX_JOINTS][9], r[MAX_JOINTS][3], S[MAX_JOINTS][6], v[MAX_JOINTS][6], c[MAX_JOINTS][6];
    double IA[MAX_JOINTS][36], pA[MAX_JOINTS][6], U[MAX_JOINTS][6], D[MAX_JOINTS], u[MAX_JOINTS];
    for (int j = 0; j < n; j++) {
        double R[9];
        joint_pose(arm, j, q[j], R, r[j]);
        for (int i = 0; i < 3; i++)
            for (int k = 0; k < 3; k++) E[j][3 * i + k] = R[3 * k + i]; /* E = R^T: parent to child */
        for (int i = 0; i < 3; i++) {
            S[j][i] = arm->prismatic[j] ? 0.0 : arm->axis[j][i];
            S[j][3 + i] = arm->prismatic[j] ? arm->axis[j][i] : 0.0;
        }
        double vJ[6], Iv[6];
        for (int i = 0; i < 6; i++) vJ[i] = S[j][i] * qd[j];
        if (j == 0) {
            memcpy(v[j], vJ, sizeof vJ);
        } else {
            motion_to_child(E[j], r[j], v[j - 1], v[j]);
            for (int i = 0; i < 6; i++) v[j][i] += vJ[i];
        }
        cross_motion(v[j], vJ, c[j]);
        memcpy(IA[j], arm->inertia[j], sizeof IA[j]);
        if (j == n - 1 && comp->data.load_active && V(payload_mass) > 0.0) {
            const double com[3] = {V(payload_com_x), V(payload_com_y), V(payload_com_z)}, point[9] = {0};
            add_body_inertia(V(payload_mass), com, point, IA[j]);
        }
        mat6_vec(IA[j], v[j], Iv);
        cross_force(v[j], Iv, pA[j]);
    }
    for (int j = n - 1; j >= 0; j--) {
        mat6_vec(IA[j], S[j], U[j]);
        double SpA = 0.0;
        D[j] = arm->armature[j];
        for (int i = 0; i < 6; i++) {
            D[j] += S[j][i] * U[j][i];
            SpA += S[j][i] * pA[j][i];
        }
        u[j] = tau[j] - SpA;
        if (j == 0) continue;
        double Ia[36], pa[6], Iac[6], pa_parent[6];
        for (int i = 0; i < 6; i++)
            for (int k = 0; k < 6; k++) Ia[6 * i + k] = IA[j][6 * i + k] - U[j][i] * U[j][k] / D[j];
        mat6_vec(Ia, c[j], Iac);
        for (int i = 0; i < 6; i++) pa[i] = pA[j][i] + Iac[i] + U[j][i] * u[j] / D[j];
        add_inertia_to_parent(E[j], r[j], Ia, IA[j - 1]);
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
        qdd[j] = (u[j] - Ua) / D[j];
        for (int i = 0; i < 6; i++) a_parent[i] = a[i] + S[j][i] * qdd[j];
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
