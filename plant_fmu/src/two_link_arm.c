/* Physics of the two-link arm of Yi & Zhai (2019), Section 4, eq. (22):
 *     M(q) qddot + C(q, qdot) qdot + G(q) = tau + tau_ext + tau_d(t)
 * with point masses at the link tips, rotor inertias J1, J2, no friction, a disturbance torque
 * tau_d(t) given as a sum of sinusoids per joint (eq. 24), and a load change of m2 at t_load. */
#include <math.h>

#include "model.h"

#define N_SINUSOIDS 4
_Static_assert(VR_d1_phase4 == VR_d1_amp1 + 3 * N_SINUSOIDS - 1, "joint 1 sinusoids must be consecutive");
_Static_assert(VR_d2_phase4 == VR_d2_amp1 + 3 * N_SINUSOIDS - 1, "joint 2 sinusoids must be consecutive");

/* No constant data beyond the parameters, no arrays. */
bool model_load(ModelInstance *comp, const char *resource_dir) {
    (void)comp; (void)resource_dir;
    return true;
}

void model_unload(ModelInstance *comp) { (void)comp; }

size_t model_array_size(const ModelInstance *comp, unsigned int vr) {
    (void)comp; (void)vr;
    return 1;
}

size_t model_continuous_states(const ModelInstance *comp, size_t index[N_STATES]) {
    (void)comp;
    for (size_t k = 0; k < N_STATES; k++) index[k] = k; /* q1, q2, qdot1, qdot2 */
    return N_STATES;
}

const char *model_check(const ModelInstance *comp, ValueReference vr, double value) {
    (void)comp;
    switch (vr) {
    case VR_m1: case VR_m2: case VR_m2_load: case VR_l1: case VR_l2: case VR_max_step:
        return value > 0.0 ? NULL : "must be > 0";
    case VR_J1: case VR_J2:
        return value >= 0.0 ? NULL : "must be >= 0";
    case VR_load_change:
        return (value == 0.0 || value == 1.0) ? NULL : "must be a Boolean";
    default:
        return NULL;
    }
}

static double payload_mass(const ModelInstance *comp) { return comp->data.load_active ? V(m2_load) : V(m2); }

static double sinusoid_sum(double t, double offset, const double amp_omega_phase[3 * N_SINUSOIDS]) {
    double sum = offset;
    for (int k = 0; k < N_SINUSOIDS; k++) {
        const double *term = &amp_omega_phase[3 * k];
        if (term[0] != 0.0) sum += term[0] * sin(term[1] * t + term[2]); /* unused terms cost no sin() */
    }
    return sum;
}

/* tau_d(t) of eq. (24), generalised: offset + sum_k amp_k sin(omega_k t + phase_k) per joint [N m].
 * The variables of one joint are consecutive in variables.def: amp1, omega1, phase1, amp2, ... */
void model_time_terms(const ModelInstance *comp, double t, double tau_d[N_TIME_TERMS]) {
    tau_d[0] = sinusoid_sum(t, V(d1_offset), &V(d1_amp1));
    tau_d[1] = sinusoid_sum(t, V(d2_offset), &V(d2_amp1));
}

/* tau_d at t0 + j dt (j < count): each sinusoid's sine and cosine at t0, then turned on by the angle
 * omega dt per point. A rotation's rounding adds a few ulp per point: over the grid's 33 points at most
 * about 1e-14 of the amplitude, where sin() itself at t is no closer than omega t's own rounding. The
 * sinusoids turn side by side (their rotations are independent: the CPU overlaps them). */
void model_time_terms_grid(const ModelInstance *comp, double t0, double dt, int count, double tau_d[][N_TIME_TERMS]) {
    const double offset[N_TIME_TERMS] = {V(d1_offset), V(d2_offset)};
    const double *sinusoids[N_TIME_TERMS] = {&V(d1_amp1), &V(d2_amp1)};
    double amp[N_TIME_TERMS * N_SINUSOIDS], s[N_TIME_TERMS * N_SINUSOIDS], c[N_TIME_TERMS * N_SINUSOIDS];
    double s_turn[N_TIME_TERMS * N_SINUSOIDS], c_turn[N_TIME_TERMS * N_SINUSOIDS];
    int joint_of[N_TIME_TERMS * N_SINUSOIDS], n = 0;
    for (int joint = 0; joint < N_TIME_TERMS; joint++) {
        for (int k = 0; k < N_SINUSOIDS; k++) { /* in model_time_terms' order: the same sums */
            const double *term = &sinusoids[joint][3 * k];
            if (term[0] == 0.0) continue;
            const double angle = term[1] * t0 + term[2], turn = term[1] * dt;
            amp[n] = term[0], joint_of[n] = joint;
            s[n] = sin(angle), c[n] = cos(angle); /* one sincos call each, as GCC and Clang merge them */
            s_turn[n] = sin(turn), c_turn[n] = cos(turn);
            n++;
        }
    }
    for (int j = 0; j < count; j++) {
        tau_d[j][0] = offset[0];
        tau_d[j][1] = offset[1];
        for (int a = 0; a < n; a++) {
            tau_d[j][joint_of[a]] += amp[a] * s[a];
            const double s_next = s[a] * c_turn[a] + c[a] * s_turn[a];
            c[a] = c[a] * c_turn[a] - s[a] * s_turn[a];
            s[a] = s_next;
        }
    }
}

void model_derivatives(const ModelInstance *comp, const double tau_d[N_TIME_TERMS], const double x[N_STATES],
                       double dx[N_STATES]) {
    const double m1 = V(m1), m2 = payload_mass(comp), l1 = V(l1), l2 = V(l2), g = V(g);
    const double q1 = x[0], q2 = x[1], qd1 = x[2], qd2 = x[3];
    const double c1 = cos(q1), s1 = sin(q1), c2 = cos(q2), s2 = sin(q2);
    const double c12 = c1 * c2 - s1 * s2; /* cos(q1 + q2) from the two sincos pairs */
    const double m2l1l2 = m2 * l1 * l2;

    /* eq. (22): inertia matrix */
    const double M11 = (m1 + m2) * l1 * l1 + m2 * l2 * l2 + 2.0 * m2l1l2 * c2 + V(J1);
    const double M12 = m2 * l2 * l2 + m2l1l2 * c2;
    const double M22 = m2 * l2 * l2 + V(J2);
    /* eq. (22): Coriolis and centrifugal torques C(q, qdot) qdot */
    const double Cqd1 = -m2l1l2 * s2 * qd2 * qd1 - m2l1l2 * s2 * (qd1 + qd2) * qd2;
    const double Cqd2 = m2l1l2 * s2 * qd1 * qd1;
    /* eq. (22): gravity */
    const double G1 = (m1 + m2) * l1 * g * c1 + m2 * l2 * g * c12;
    const double G2 = m2 * l2 * g * c12;

    const double b1 = V(tau1) + V(tau_ext1) + tau_d[0] - Cqd1 - G1;
    const double b2 = V(tau2) + V(tau_ext2) + tau_d[1] - Cqd2 - G2;

    /* qddot = M^-1 b; M is symmetric positive definite for positive masses and lengths */
    const double det = M11 * M22 - M12 * M12;
    dx[0] = qd1;
    dx[1] = qd2;
    dx[2] = (M22 * b1 - M12 * b2) / det;
    dx[3] = (M11 * b2 - M12 * b1) / det;
}

void model_initialize(ModelInstance *comp) {
    comp->data.x[0] = V(q1_start);
    comp->data.x[1] = V(q2_start);
    comp->data.x[2] = V(qdot1_start);
    comp->data.x[3] = V(qdot2_start);
}

double model_next_event(const ModelInstance *comp, double t) {
    (void)t; /* one event at most, and it is pending until handled */
    return (V(load_change) != 0.0 && !comp->data.load_active) ? V(t_load) : INFINITY;
}

void model_handle_event(ModelInstance *comp, double t) {
    core_log(comp, STATUS_OK, "logEvents", "t = %g s: load change, m2 = %g kg", t, V(m2_load));
    comp->data.load_active = true;
}

void model_update_outputs(ModelInstance *comp, double t) {
    double dx[N_STATES], tau_d[N_TIME_TERMS];
    model_time_terms(comp, t, tau_d);
    model_derivatives(comp, tau_d, comp->data.x, dx);
    V(q1) = comp->data.x[0];
    V(q2) = comp->data.x[1];
    V(qdot1) = comp->data.x[2];
    V(qdot2) = comp->data.x[3];
    V(qddot1) = dx[2];
    V(qddot2) = dx[3];
    V(tau_d1) = tau_d[0];
    V(tau_d2) = tau_d[1];
    V(m2_actual) = payload_mass(comp);
}
