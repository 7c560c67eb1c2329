/* Spatial vector algebra (Featherstone, Rigid Body Dynamics Algorithms, 2008, ch. 2) for the
 * articulated-body algorithm: 6-vectors [angular; linear], Plücker transforms given as (E, r), E the
 * rotation from parent to child coordinates and r the child's origin in parent coordinates. 3x3
 * matrices are row-major double[9], 6x6 ones row-major double[36]. */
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

/* out = A B for 3x3 A, B */
static inline void mat3_mul(const double A[9], const double B[9], double out[9]) {
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++) out[3 * i + k] = A[3 * i] * B[k] + A[3 * i + 1] * B[3 + k] + A[3 * i + 2] * B[6 + k];
}

/* out = A^T B for 3x3 A, B */
static inline void mat3t_mul(const double A[9], const double B[9], double out[9]) {
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++) out[3 * i + k] = A[i] * B[k] + A[3 + i] * B[3 + k] + A[6 + i] * B[6 + k];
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

/* v x* f for a motion vector v and a force vector f */
static inline void cross_force(const double v[6], const double f[6], double out[6]) {
    double a[3], b[3];
    cross3(v, f, a);
    cross3(v + 3, f + 3, b);
    for (int i = 0; i < 3; i++) out[i] = a[i] + b[i];
    cross3(v, f + 3, out + 3);
}

/* M v for a symmetric 6x6 M, as the sum of M's rows weighted by v: six independent sums that the
 * compiler can run side by side (a row-times-vector loop is one chain of dependent additions) */
static inline void sym6_vec(const double M[36], const double v[6], double out[6]) {
    for (int i = 0; i < 6; i++) out[i] = M[i] * v[0];
    for (int k = 1; k < 6; k++)
        for (int i = 0; i < 6; i++) out[i] += M[6 * k + i] * v[k];
}

/* M c for a symmetric 6x6 M and a velocity product c = v x (e_k qd), whose entries 2 and 5 are zero */
static inline void sym6_vec_c(const double M[36], const double c[6], double out[6]) {
    for (int i = 0; i < 6; i++) out[i] = M[i] * c[0] + M[6 + i] * c[1] + M[18 + i] * c[3] + M[24 + i] * c[4];
}

/* out = E^T S E for a symmetric 3x3 S: symmetric, its upper triangle computed */
static inline void rotate_symmetric(const double E[9], const double S[9], double out[9]) {
    double T[9];
    mat3_mul(S, E, T);
    for (int i = 0; i < 3; i++)
        for (int k = i; k < 3; k++) out[3 * i + k] = out[3 * k + i] = E[i] * T[k] + E[3 + i] * T[3 + k] + E[6 + i] * T[6 + k];
}

/* out = base + X^T (I - U W^T) X for a symmetric 6x6 I - U W^T (an articulated inertia less the part the
 * joint takes, U W^T = U U^T / D) in child coordinates, X = [E 0; -E [r]x E]. By 3x3 blocks of
 * I - U W^T = [A B; B^T C]: with A' = E^T A E, B' = E^T B E, C' = E^T C E (rotated to the parent's
 * axes), the shift to the parent's origin gives [A' + Y + Y^T - [r]x C' [r]x, B''; B''^T, C'] with
 * Y = [r]x B'^T and B'' = B' + [r]x C'. */
static inline void articulated_to_parent(const double E[9], const double r[3], const double I[36], const double U[6],
                                         const double W[6], const double base[36], double out[36]) {
    double A[9], B[9], C[9];
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++) {
            A[3 * i + k] = I[6 * i + k] - U[i] * W[k];
            B[3 * i + k] = I[6 * i + k + 3] - U[i] * W[k + 3];
            C[3 * i + k] = I[6 * (i + 3) + k + 3] - U[i + 3] * W[k + 3];
        }
    double Ar[9], Br[9], Cr[9], T[9];
    rotate_symmetric(E, A, Ar);
    rotate_symmetric(E, C, Cr);
    mat3_mul(B, E, T);
    mat3t_mul(E, T, Br);
    /* [r]x M, column by column: ([r]x M)_ik = (r x M_k)_i for column M_k */
    double rxC[9], Y[9], Bs[9];
    for (int k = 0; k < 3; k++) {
        const double Ck[3] = {Cr[k], Cr[3 + k], Cr[6 + k]};
        double a[3], b[3];
        cross3(r, Ck, a);
        cross3(r, &Br[3 * k], b); /* column k of B'^T is row k of B' */
        for (int i = 0; i < 3; i++) {
            rxC[3 * i + k] = a[i];
            Y[3 * i + k] = b[i];
        }
    }
    for (int i = 0; i < 9; i++) Bs[i] = Br[i] + rxC[i];
    /* ([r]x C' [r]x)_ik = row i of [r]x C' times column k of [r]x = -(r x row i of [r]x C')_k: symmetric */
    double rCr[9];
    for (int i = 0; i < 3; i++) {
        double row[3];
        cross3(r, &rxC[3 * i], row);
        for (int k = 0; k < 3; k++) rCr[3 * i + k] = -row[k];
    }
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++) {
            out[6 * i + k] = base[6 * i + k] + (Ar[3 * i + k] + Y[3 * i + k] + Y[3 * k + i] - rCr[3 * i + k]);
            out[6 * i + k + 3] = base[6 * i + k + 3] + Bs[3 * i + k];
            out[6 * (i + 3) + k] = base[6 * (i + 3) + k] + Bs[3 * k + i];
            out[6 * (i + 3) + k + 3] = base[6 * (i + 3) + k + 3] + Cr[3 * i + k];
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
