/* Physics of the serial arm of revolute and prismatic joints a URDF describes, its joint count,
 * damping, friction and limits read at instantiation from resources/arm.txt (plant_fmu/urdf/arm_file.py):
 *     M(q) qddot + C(q, qdot) qdot + G(q) = tau + tau_ext + tau_d(t) - damping qdot - friction(qdot)
 * with reflected rotor inertias (armature) on M's diagonal, Coulomb friction smoothed as
 * friction tanh(qdot / friction_velocity), gravity g along world -z, disturbance torques as sums of
 * sinusoids per joint, and a point-mass payload at the flange (the last joint's frame) from t_load.
 * qddot comes from Featherstone's articulated-body algorithm (RBDA, 2008, table 7.1), O(n), generated
 * for the arm at build time with its constants as literals (arm_aba.h, plant_fmu/urdf/aba_codegen.py). */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"
#include "arm_aba.h" /* generated for the arm: arm_aba(), ABA_JOINTS */

#define N_SINUSOIDS 4
#define DISTURBANCE_TERMS (1 + 3 * N_SINUSOIDS) /* offset, then amp, omega, phase per sinusoid */
_Static_assert(VR_d2_offset == VR_d1_offset + DISTURBANCE_TERMS, "a joint's disturbance terms must be consecutive");
_Static_assert(VR_q12 == VR_q1 + MAX_JOINTS - 1, "the joints' values of a signal must be consecutive");

#define VJ(name, j) (comp->data.value[VR_##name##1 + (j)]) /* joint j's (0-based) value of q1..q12 etc. */

/* What the C reads of the arm at run time; its frames, origins, inertias and armatures are literals in
 * the generated arm_aba.h (plant_fmu/urdf/aba_codegen.py), built from the same arm file. */
typedef struct {
    int n;
    double damping[MAX_JOINTS], friction[MAX_JOINTS];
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
    p++;
    double v[NUMBERS_PER_JOINT];
    for (int k = 0; k < NUMBERS_PER_JOINT; k++) {
        char *end;
        errno = 0;
        v[k] = strtod(p, &end);
        if (end == p || errno == ERANGE) return "a joint line has 30 numbers after its type";
        p = end;
    }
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
    if (!problem && arm->n != ABA_JOINTS)
        problem = "its joint count is not the compiled dynamics' (arm_aba.h): the FMU is damaged";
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
    /* the payload at the flange once it is picked up */
    const double payload_mass = comp->data.load_active ? V(payload_mass) : 0.0;
    const double payload_com[3] = {V(payload_com_x), V(payload_com_y), V(payload_com_z)};
    arm_aba(q, qd, tau, V(g), payload_mass, payload_com, dx + MAX_JOINTS);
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
