/* Spatial vector algebra (Featherstone, Rigid Body Dynamics Algorithms, 2008, ch. 2) for the
 * articulated-body algorithm: 6-vectors [angular; linear], Plücker transforms given as (E, r), E the
 * rotation from parent to child coordinates and r the child's origin in parent coordinates. */
#ifndef SPATIAL_H
#define SPATIAL_H

static inline void cross3(const double a[3], const double b[3], double out[3]) {
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
}

static inline void mat3_vec(const double E[9], const double v[3], double out[3]) {
    for (int i = 0; i < 3; i++) out[i] = E[3 * i] * v[0] + E[3 * i + 1] * v[1] + E[3 * i + 2] * v[2];
}

static inline void mat3t_vec(const double E[9], const double v[3], double out[3]) {
    for (int i = 0; i < 3; i++) out[i] = E[i] * v[0] + E[3 + i] * v[1] + E[6 + i] * v[2];
}

/* X m: a motion vector from parent to child coordinates: [E w; E (v - r x w)] */
static inline void motion_to_child(const double E[9], const double r[3], const double m[6], double out[6]) {
    double rxw[3], d[3];
    cross3(r, m, rxw);
    for (int i = 0; i < 3; i++) d[i] = m[3 + i] - rxw[i];
    mat3_vec(E, m, out);
    mat3_vec(E, d, out + 3);
}

/* X^T f: a force vector from child to parent coordinates: [E^T n + r x E^T f; E^T f] */
static inline void force_to_parent(const double E[9], const double r[3], const double f[6], double out[6]) {
    double n[3], rxf[3];
    mat3t_vec(E, f + 3, out + 3);
    mat3t_vec(E, f, n);
    cross3(r, out + 3, rxf);
    for (int i = 0; i < 3; i++) out[i] = n[i] + rxf[i];
}

/* v x m for motion vectors v, m */
static inline void cross_motion(const double v[6], const double m[6], double out[6]) {
    double a[3], b[3];
    cross3(v, m, out);
    cross3(v, m + 3, a);
    cross3(v + 3, m, b);
    for (int i = 0; i < 3; i++) out[3 + i] = a[i] + b[i];
}

/* v x* f for a motion vector v and a force vector f */
static inline void cross_force(const double v[6], const double f[6], double out[6]) {
    double a[3], b[3];
    cross3(v, f, a);
    cross3(v + 3, f + 3, b);
    for (int i = 0; i < 3; i++) out[i] = a[i] + b[i];
    cross3(v, f + 3, out + 3);
}

static inline void mat6_vec(const double M[36], const double v[6], double out[6]) {
    for (int i = 0; i < 6; i++) {
        double sum = 0.0;
        for (int k = 0; k < 6; k++) sum += M[6 * i + k] * v[k];
        out[i] = sum;
    }
}

/* parent += X^T I X, I a 6x6 (articulated) inertia in child coordinates, X = [E 0; -E [r]x E] */
static inline void add_inertia_to_parent(const double E[9], const double r[3], const double I[36],
                                         double parent[36]) {
    double X[36] = {0}, IX[36];
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++) {
            X[6 * i + k] = E[3 * i + k];
            X[6 * (i + 3) + k + 3] = E[3 * i + k];
        }
    /* -E [r]x: column k of [r]x is r x e_k */
    for (int k = 0; k < 3; k++) {
        double e[3] = {0}, col[3], Ecol[3];
        e[k] = 1.0;
        cross3(r, e, col);
        mat3_vec(E, col, Ecol);
        for (int i = 0; i < 3; i++) X[6 * (i + 3) + k] = -Ecol[i];
    }
    for (int i = 0; i < 6; i++)
        for (int k = 0; k < 6; k++) {
            double sum = 0.0;
            for (int m = 0; m < 6; m++) sum += I[6 * i + m] * X[6 * m + k];
            IX[6 * i + k] = sum;
        }
    for (int i = 0; i < 6; i++)
        for (int k = 0; k < 6; k++) {
            double sum = 0.0;
            for (int m = 0; m < 6; m++) sum += X[6 * m + i] * IX[6 * m + k];
            parent[6 * i + k] += sum;
        }
}

/* The spatial inertia about a body's origin of mass m with centre of mass c and rotational inertia
 * Ic about c (row-major 3x3), added to I: [Ic - m [c]x^2, m [c]x; -m [c]x, m 1] */
static inline void add_body_inertia(double m, const double c[3], const double Ic[9], double I[36]) {
    const double C[9] = {0, -c[2], c[1], c[2], 0, -c[0], -c[1], c[0], 0};
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++) {
            double cc = 0.0; /* ([c]x [c]x)_ik */
            for (int j = 0; j < 3; j++) cc += C[3 * i + j] * C[3 * j + k];
            I[6 * i + k] += Ic[3 * i + k] - m * cc;
            I[6 * i + k + 3] += m * C[3 * i + k];
            I[6 * (i + 3) + k] += -m * C[3 * i + k];
        }
    for (int i = 0; i < 3; i++) I[6 * (i + 3) + i + 3] += m;
}

#endif
