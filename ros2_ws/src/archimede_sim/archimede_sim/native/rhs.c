/* The compiled right-hand side of the Archimede model and its integrators.
 *
 * Why all of it is in C: one call must do M(q), F(q,u), the S-structure springs, the rim-sampled
 * wheel-terrain contact with friction, the held motor torques, the extensions and the Cholesky
 * solve, so that no Python runs inside an integration step. The generated functions (am_*) come
 * from archimede_sim.derive; the extension dispatcher am_extensions from archimede_sim.extensions.
 *
 * State x = [q (23), u (23)]. Joint order: beta fl1 fl2 fr1 fr2 rl1 rl2 rr1 rr2 (q[7..14]),
 * steer fl fr rl rr (q[15..18]), wheel spin fl fr rl rr (q[19..22]).
 */
#include <math.h>
#include <string.h>

#include "s_spring.h"

#define NDOF 23
#define NX 46
#define NTRI 276
#define NWK 150 /* per wheel: centre 3, frame 9, Jv 69, Jw 69 */
#define MAX_RIM 1440

void am_mass_forcing(const double *q, const double *u, const double *p, double *out);
void am_qdot(const double *q, const double *u, double *out);
void am_wheel_kinematics(const double *q, const double *p, double *out);
void am_points(const double *q, const double *p, double *out);
/* The extensions (archimede_sim.extensions): generalised forces, given the model's spring numbers
 * (m0, k, f: 8 each, joint order) and ground numbers (kg, cg, sigma); and the contact hook, which
 * may turn the geometric penetration into the ground's share of it (a compliance in series). */
void am_extensions(double t, const double *q, const double *u, const double *ep, const double *m0,
                   const double *k_spring, const double *sharpness, double kg, double cg, double sigma,
                   double *Q, double *D, double *Kb);
double am_contact_penetration(const double *ep, double pen, double kg, double sigma, double *dpen);

typedef struct {
    const double *p;       /* generated-model parameters */
    const double *ep;      /* extension parameters */
    double m0[8], k_spring[8], sharpness[8], c_joint[8];
    double kg, cg, sigma;
    double damping_depth;  /* c_g ramps in smoothly over this penetration */
    double gam[6];         /* Makkar g1..g6 */
    double radius;
    int n_rim;             /* rim samples over the full circle */
    int centroid_penetration; /* 1: p = R - |centroid - centre| of the arc (the paper's Fig. 7) */
    int n_contacts;        /* out: contact regions in the last evaluation */
    const double *heights; /* terrain grid, row j = y0 + j dy */
    int nx, ny;
    double x0, y0, dx, dy;
    const double *block_max; /* max height over blocks of block x block cells (row-major) */
    const double *block_min; /* and min */
    int block, nbx, nby;
    /* Motors, steer fl..rr then drive fl..rr. The firmware holds its PWM duty over a control
     * period; the DC motor's back-EMF acts continuously, so the shaft torque
     * clip(stall (duty - w / w0), cap) is evaluated at every call (cap 0: torque off). */
    double duty[8], tau_cap[8];
    double stall_torque, no_load_speed;
    long n_rhs;            /* out: right-hand side evaluations */
    /* work */
    double mf[NTRI + NDOF];
    double L[NDOF * NDOF];
    double wk[4 * NWK];
    double Q[NDOF];
    double D[NDOF * NDOF]; /* dQ/du of damping-like terms (filled when want_jac) */
    double Kb[8];          /* dQ/dbeta of the S-structure springs (filled when want_jac) */
    int want_jac;
} am_sim;

/* ------------------------------------------------------------------ terrain */
/* Depth of point P below the terrain, measured along the terrain normal, which it writes to n; for
 * a point above the terrain only the (negative) height difference h - P_z is returned and n is left
 * alone: most rim samples tested are above the ground and need neither the gradient nor the sqrt.
 * idx, idy: the reciprocal grid spacings (divisions were most of a look-up's cost). */
static double terrain_depth(const am_sim *s, const double *P, double *n, double idx, double idy)
{
    double fx = (P[0] - s->x0) * idx, fy = (P[1] - s->y0) * idy;
    int cx = 1, cy = 1; /* 0 when clamped: no slope across that edge */
    double xmax = (double)(s->nx - 1), ymax = (double)(s->ny - 1);
    if (fx < 0.0) { fx = 0.0; cx = 0; } else if (fx > xmax) { fx = xmax; cx = 0; }
    if (fy < 0.0) { fy = 0.0; cy = 0; } else if (fy > ymax) { fy = ymax; cy = 0; }
    int i = (int)fx, j = (int)fy;
    if (i > s->nx - 2) i = s->nx - 2;
    if (j > s->ny - 2) j = s->ny - 2;
    double tx = fx - i, ty = fy - j;
    const double *r0 = s->heights + (long)j * s->nx + i, *r1 = r0 + s->nx;
    double h00 = r0[0], h10 = r0[1], h01 = r1[0], h11 = r1[1];
    double h = (h00 * (1 - tx) + h10 * tx) * (1 - ty) + (h01 * (1 - tx) + h11 * tx) * ty;
    if (h <= P[2]) return h - P[2];
    double gx = cx ? ((h10 - h00) * (1 - ty) + (h11 - h01) * ty) * idx : 0.0;
    double gy = cy ? ((h01 - h00) * (1 - tx) + (h11 - h10) * tx) * idy : 0.0;
    double inv = 1.0 / sqrt(1.0 + gx * gx + gy * gy);
    n[0] = -gx * inv; n[1] = -gy * inv; n[2] = inv;
    return (h - P[2]) * inv;
}

/* Highest (returned) and lowest (*zmin) terrain points in the square [x - r, x + r] x [y - r, y + r],
 * bounded by the block maxima and minima. */
static double local_zrange(const am_sim *s, double x, double y, double r, double *zmin)
{
    double bx = s->dx * s->block, by = s->dy * s->block;
    int i0 = (int)floor((x - r - s->x0) / bx), i1 = (int)floor((x + r - s->x0) / bx);
    int j0 = (int)floor((y - r - s->y0) / by), j1 = (int)floor((y + r - s->y0) / by);
    /* outside the grid the terrain continues at its edge heights: clamp to the edge blocks */
    if (i0 < 0) i0 = 0;
    if (j0 < 0) j0 = 0;
    if (i1 > s->nbx - 1) i1 = s->nbx - 1;
    if (j1 > s->nby - 1) j1 = s->nby - 1;
    if (i0 > s->nbx - 1) i0 = s->nbx - 1;
    if (j0 > s->nby - 1) j0 = s->nby - 1;
    if (i1 < 0) i1 = 0;
    if (j1 < 0) j1 = 0;
    double z = -INFINITY, lo = INFINITY;
    for (int j = j0; j <= j1; j++)
        for (int i = i0; i <= i1; i++) {
            double v = s->block_max[j * s->nbx + i], w = s->block_min[j * s->nbx + i];
            if (v > z) z = v;
            if (w < lo) lo = w;
        }
    *zmin = lo;
    return z;
}

/* ------------------------------------------------------------------ friction */
/* Makkar eq. (8): mu(v) and mu(v)/v, mu'(v), robust at v -> 0. */
static void makkar(const double *g, double v, double *mu, double *mu_over_v, double *dmu)
{
    if (g[0] == 0.0 && g[3] == 0.0 && g[5] == 0.0) { *mu = *mu_over_v = *dmu = 0.0; return; } /* friction off */
    double t2 = tanh(g[1] * v), t3 = tanh(g[2] * v), t5 = tanh(g[4] * v);
    *mu = g[0] * (t2 - t3) + g[3] * t5 + g[5] * v;
    *dmu = g[0] * (g[1] * (1 - t2 * t2) - g[2] * (1 - t3 * t3)) + g[3] * g[4] * (1 - t5 * t5) + g[5];
    if (v > 1e-9) *mu_over_v = *mu / v;
    else *mu_over_v = g[0] * (g[1] - g[2]) + g[3] * g[4] + g[5];
}

/* ------------------------------------------------------------------ contact */
/* The generalised speeds a wheel's contact point depends on: the base, the bogie and its own leg. */
#define NCOLS 11
static void wheel_columns(int w, int *cols)
{
    for (int k = 0; k < 7; k++) cols[k] = k;
    cols[7] = 7 + 2 * w; cols[8] = 8 + 2 * w; cols[9] = 15 + w; cols[10] = 19 + w;
}

static void add_region(am_sim *s, const double *wk, const int *cols, const double *u, double W2,
                       double W3, const double *cP, const double *cN)
{
    /* W2 = sum w^2, W3 = sum w^3, cP = sum w^2 P, cN = sum w^2 n. Penetration 7/6 W3/W2 is exact for
     * the parabolic depth profile of a circle on a plane and is C1 as samples enter the arc. */
    const double *C = wk, *Jv = wk + 12, *Jw = wk + 81;
    double c[3] = {cP[0] / W2, cP[1] / W2, cP[2] / W2};
    double nn = sqrt(cN[0] * cN[0] + cN[1] * cN[1] + cN[2] * cN[2]);
    double n[3] = {cN[0] / nn, cN[1] / nn, cN[2] / nn};
    double pen = (7.0 / 6.0) * W3 / W2; /* deepest penetration of the arc */
    if (s->centroid_penetration) {
        /* Penetration at the arc's centroid: the mean of the rim points of an arc of half-angle a
         * lies at R sin(a)/a from the centre, so p_c = R (1 - sin(a)/a), about a third of the depth. */
        double rr = s->radius, cosa = 1.0 - pen / rr;
        if (cosa < -1.0) cosa = -1.0;
        double a = acos(cosa);
        pen = a > 1e-4 ? rr * (1.0 - sin(a) / a) : pen / 3.0;
    }
    double dpen = 1.0; /* d(ground penetration)/d(geometric penetration): 1 unless a compliance in series */
    pen = am_contact_penetration(s->ep, pen, s->kg, s->sigma, &dpen);
    double r[3] = {c[0] - C[0], c[1] - C[1], c[2] - C[2]};
    /* contact-point Jacobian Jc = Jv - [r]x Jw, on the wheel's columns only (3 x NCOLS) */
    double Jc[3 * NCOLS];
    for (int m = 0; m < NCOLS; m++) {
        int k = cols[m];
        double w0 = Jw[k], w1 = Jw[NDOF + k], w2 = Jw[2 * NDOF + k];
        Jc[m] = Jv[k] + (w1 * r[2] - w2 * r[1]);
        Jc[NCOLS + m] = Jv[NDOF + k] + (w2 * r[0] - w0 * r[2]);
        Jc[2 * NCOLS + m] = Jv[2 * NDOF + k] + (w0 * r[1] - w1 * r[0]);
    }
    double v[3] = {0, 0, 0};
    for (int m = 0; m < NCOLS; m++) {
        double uk = u[cols[m]];
        v[0] += Jc[m] * uk;
        v[1] += Jc[NCOLS + m] * uk;
        v[2] += Jc[2 * NCOLS + m] * uk;
    }
    double vn = v[0] * n[0] + v[1] * n[1] + v[2] * n[2];
    double ramp = 1.0;
    if (pen < s->damping_depth) { double z = pen / s->damping_depth; ramp = z * z * (3.0 - 2.0 * z); }
    double cg = s->cg * ramp * dpen; /* the ground's damping acts on the ground's own deformation rate */
    double fn = s->kg * pow(pen, s->sigma) - cg * vn;
    int pushing = fn > 0.0;
    if (!pushing) fn = 0.0;
    double vt[3] = {v[0] - vn * n[0], v[1] - vn * n[1], v[2] - vn * n[2]};
    double sp = sqrt(vt[0] * vt[0] + vt[1] * vt[1] + vt[2] * vt[2]);
    double mu, mu_v, dmu;
    makkar(s->gam, sp, &mu, &mu_v, &dmu);
    double F[3];
    for (int a = 0; a < 3; a++) F[a] = fn * n[a] - mu_v * fn * vt[a];
    for (int m = 0; m < NCOLS; m++)
        s->Q[cols[m]] += Jc[m] * F[0] + Jc[NCOLS + m] * F[1] + Jc[2 * NCOLS + m] * F[2];
    s->n_contacts++;
    if (!s->want_jac) return;
    /* K = dF/dv (3x3), then D += Jc^T K Jc */
    double K[9], t[3] = {0, 0, 0}, P[9];
    if (sp > 1e-9) for (int a = 0; a < 3; a++) t[a] = vt[a] / sp;
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++) P[3 * a + b] = (a == b) - n[a] * n[b];
    double dfn = pushing ? -cg : 0.0; /* dfn/dvn */
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++) {
            double tt = t[a] * t[b];
            K[3 * a + b] = dfn * n[a] * n[b] - mu * dfn * t[a] * n[b]
                           - fn * (dmu * tt + mu_v * (P[3 * a + b] - tt));
        }
    double KJ[3 * NCOLS];
    for (int a = 0; a < 3; a++)
        for (int m = 0; m < NCOLS; m++)
            KJ[a * NCOLS + m] = K[3 * a] * Jc[m] + K[3 * a + 1] * Jc[NCOLS + m] + K[3 * a + 2] * Jc[2 * NCOLS + m];
    for (int i = 0; i < NCOLS; i++)
        for (int m = 0; m < NCOLS; m++)
            s->D[cols[i] * NDOF + cols[m]] += Jc[i] * KJ[m] + Jc[NCOLS + i] * KJ[NCOLS + m]
                                              + Jc[2 * NCOLS + i] * KJ[2 * NCOLS + m];
}

static void wheel_contact(am_sim *s, int wheel, const double *wk, const double *u)
{
    int cols[NCOLS];
    wheel_columns(wheel, cols);
    const double *C = wk, *R = wk + 3;
    double e1[3] = {R[1], R[4], R[7]}, e2[3] = {R[2], R[5], R[8]}; /* wheel plane: T.y, T.z */
    double rad = s->radius;
    double zmin;
    double zmax = local_zrange(s, C[0], C[1], rad, &zmin);
    int flat = zmax == zmin; /* one plane under the whole wheel: no grid lookups needed */
    double A = hypot(e1[2], e2[2]);
    int n = s->n_rim;
    double step = 2.0 * M_PI / n;
    int k0, k1;
    int full = 0;
    if (A < 1e-12) { /* wheel lying flat: rim at constant height */
        if (C[2] > zmax) return;
        full = 1;
    } else {
        double c = (zmax - C[2]) / (rad * A);
        if (c <= -1.0) return;
        if (c >= 1.0) full = 1;
        else {
            double top = atan2(e2[2], e1[2]);
            double bottom = top + M_PI;
            double hw = M_PI - acos(c);
            k0 = (int)floor((bottom - hw) / step);
            k1 = (int)ceil((bottom + hw) / step);
        }
    }
    if (full) { k0 = 0; k1 = n - 1; }
    int count = k1 - k0 + 1;
    if (count > n) count = n;
    if (count > MAX_RIM) count = MAX_RIM;
    /* Rim samples in order; contiguous penetrating runs are the contact arcs. A window that starts at
     * the arc's edge is scanned once, accumulating as it goes; a full circle is sampled first, then
     * scanned from a sample that does not penetrate (an arc may wrap past the window's end). */
    double P[MAX_RIM][3], Nn[MAX_RIM][3], d[MAX_RIM];
    const double idx = 1.0 / s->dx, idy = 1.0 / s->dy;
    double th0 = k0 * step, ct = cos(th0), st = sin(th0), cs = cos(step), sn = sin(step);
    /* the sums in scalars (registers, not memory: this loop is most of the contact's cost) */
    double W2 = 0, W3 = 0, p0 = 0, p1 = 0, p2 = 0, n0 = 0, n1 = 0, n2 = 0;
    int open = 0;
#define RIM_ADD(dd, PP, NN) do { \
        double w2_ = (dd) * (dd); \
        W2 += w2_; W3 += w2_ * (dd); \
        p0 += w2_ * (PP)[0]; p1 += w2_ * (PP)[1]; p2 += w2_ * (PP)[2]; \
        n0 += w2_ * (NN)[0]; n1 += w2_ * (NN)[1]; n2 += w2_ * (NN)[2]; \
        open = 1; } while (0)
#define RIM_CLOSE() do { \
        const double cP_[3] = {p0, p1, p2}, cN_[3] = {n0, n1, n2}; \
        add_region(s, wk, cols, u, W2, W3, cP_, cN_); \
        W2 = W3 = p0 = p1 = p2 = n0 = n1 = n2 = 0.0; open = 0; } while (0)
    for (int i = 0; i < count; i++) {
        if (i > 0 && (i & 31) == 0) { /* re-anchor the recurrence against rounding drift */
            double th = (k0 + i) * step;
            ct = cos(th); st = sin(th);
        }
        double *Pi = full ? P[i] : P[0], *Ni = full ? Nn[i] : Nn[0];
        for (int a = 0; a < 3; a++) Pi[a] = C[a] + rad * (ct * e1[a] + st * e2[a]);
        double c_next = ct * cs - st * sn;
        st = st * cs + ct * sn;
        ct = c_next;
        double di;
        if (flat) { di = zmax - Pi[2]; Ni[0] = 0.0; Ni[1] = 0.0; Ni[2] = 1.0; }
        else di = terrain_depth(s, Pi, Ni, idx, idy); /* along the normal; only its sign if < 0 */
        if (full) d[i] = di;
        else if (di > 0.0) RIM_ADD(di, Pi, Ni);
        else if (open) RIM_CLOSE();
    }
    if (full) {
        int start = 0;
        while (start < count && d[start] > 0.0) start++;
        if (start == count) start = 0;
        for (int m = 0, i = start; m < count; m++, i = i + 1 < count ? i + 1 : 0) {
            if (d[i] > 0.0) RIM_ADD(d[i], P[i], Nn[i]);
            else if (open) RIM_CLOSE();
        }
    }
    if (open) RIM_CLOSE();
#undef RIM_ADD
#undef RIM_CLOSE
}

/* ------------------------------------------------------------------ forces */
/* Generalised forces besides M and F: springs, motors, contact, extensions. Fills s->Q (and s->D). */
static void applied(am_sim *s, double t, const double *q, const double *u)
{
    memset(s->Q, 0, sizeof s->Q);
    if (s->want_jac) memset(s->D, 0, sizeof s->D);
    for (int j = 0; j < 8; j++) {
        double slope;
        s->Q[7 + j] = am_s_spring(s->m0[j], s->k_spring[j], s->sharpness[j], q[7 + j], &slope)
                      - s->c_joint[j] * u[7 + j];
        if (s->want_jac) {
            s->D[(7 + j) * NDOF + 7 + j] -= s->c_joint[j];
            s->Kb[j] = slope;
        }
    }
    for (int k = 0; k < 8; k++) {
        int j = 15 + k;
        double cap = s->tau_cap[k];
        if (cap <= 0.0) continue;
        double slope = s->stall_torque / s->no_load_speed;
        double t = s->stall_torque * s->duty[k] - slope * u[j];
        if (t > cap) t = cap;
        else if (t < -cap) t = -cap;
        else if (s->want_jac) s->D[j * NDOF + j] -= slope;
        s->Q[j] += t;
    }
    am_wheel_kinematics(q, s->p, s->wk);
    s->n_contacts = 0;
    for (int w = 0; w < 4; w++) wheel_contact(s, w, s->wk + w * NWK, u);
    am_extensions(t, q, u, s->ep, s->m0, s->k_spring, s->sharpness, s->kg, s->cg, s->sigma, s->Q,
                  s->want_jac ? s->D : NULL, s->want_jac ? s->Kb : NULL);
}

/* ------------------------------------------------------------------ structured linear algebra */
/* M(q), and with it the stiff integrators' iteration matrix, is an arrow: each leg's four speeds
 * (beta_1, beta_2, steer, wheel) couple only with themselves and with the seven base speeds (G's
 * velocity, the chassis rates, the bogie rate), never with another leg's; contact, friction, motors
 * and extensions keep that pattern (a wheel's contact point depends on the base, the bogie and its
 * own leg). With the legs eliminated first neither Cholesky nor LU fills in: four 4 x 4 blocks and a
 * 7 x 7 Schur complement, about a third of the dense work in fixed-size loops the compiler unrolls.
 * test_sim_model_dynamics.py holds the pattern and these solves to numpy's. */
#define NB 7 /* base speeds 0..6 */
static const int LEG[4][4] = {{7, 8, 15, 19}, {9, 10, 16, 20}, {11, 12, 17, 21}, {13, 14, 18, 22}};
#define TRI(tri, i, j) (tri)[(i) * ((i) + 1) / 2 + (j)] /* packed lower triangle, i >= j */
/* layout of the Cholesky factor in s->L: leg blocks L_ll (4 x 16), W_l = M_bl L_ll^-T (4 x 7 x 4),
 * the base block's factor (7 x 7), then the reciprocal diagonals (16 + 7) */
#define CH_W 64
#define CH_B 176
#define CH_R 225

/* Dense Cholesky of an n x n row-major lower triangle in place; the reciprocal diagonal in rd. */
static int chol_dense(double *A, int n, double *rd)
{
    for (int i = 0; i < n; i++)
        for (int j = 0; j <= i; j++) {
            double sum = A[i * n + j];
            for (int k = 0; k < j; k++) sum -= A[i * n + k] * A[j * n + k];
            if (i == j) {
                if (!(sum > 0.0)) return 0;
                A[i * n + i] = sqrt(sum);
                rd[i] = 1.0 / A[i * n + i];
            } else A[i * n + j] = sum * rd[j];
        }
    return 1;
}

/* Cholesky of the packed mass matrix into s->L; returns 0 if M is not positive definite. */
static int cholesky(am_sim *s, const double *tri)
{
    double *L = s->L, *rd = L + CH_R, *S = L + CH_B;
    for (int i = 0; i < NB; i++)
        for (int j = 0; j <= i; j++) S[i * NB + j] = TRI(tri, i, j);
    for (int l = 0; l < 4; l++) {
        const int *ix = LEG[l];
        double *Ll = L + 16 * l, *W = L + CH_W + 28 * l, *r = rd + 4 * l;
        for (int a = 0; a < 4; a++)
            for (int c = 0; c <= a; c++) Ll[a * 4 + c] = TRI(tri, ix[a], ix[c]);
        if (!chol_dense(Ll, 4, r)) return 0;
        for (int i = 0; i < NB; i++) /* W row i: L_ll w = M[ix, i] */
            for (int a = 0; a < 4; a++) {
                double sum = TRI(tri, ix[a], i);
                for (int k = 0; k < a; k++) sum -= Ll[a * 4 + k] * W[i * 4 + k];
                W[i * 4 + a] = sum * r[a];
            }
        for (int i = 0; i < NB; i++)
            for (int j = 0; j <= i; j++)
                S[i * NB + j] -= W[i * 4] * W[j * 4] + W[i * 4 + 1] * W[j * 4 + 1] + W[i * 4 + 2] * W[j * 4 + 2]
                                 + W[i * 4 + 3] * W[j * 4 + 3];
    }
    return chol_dense(S, NB, rd + 16);
}

/* Solves M x = b in place with the factor of cholesky(). */
static void chol_solve(const double *L, double *b)
{
    const double *rd = L + CH_R, *Lb = L + CH_B, *rb = rd + 16;
    double y[4][4], xb[NB];
    for (int i = 0; i < NB; i++) xb[i] = b[i];
    for (int l = 0; l < 4; l++) {
        const double *Ll = L + 16 * l, *W = L + CH_W + 28 * l, *r = rd + 4 * l;
        for (int a = 0; a < 4; a++) {
            double sum = b[LEG[l][a]];
            for (int k = 0; k < a; k++) sum -= Ll[a * 4 + k] * y[l][k];
            y[l][a] = sum * r[a];
        }
        for (int i = 0; i < NB; i++)
            xb[i] -= W[i * 4] * y[l][0] + W[i * 4 + 1] * y[l][1] + W[i * 4 + 2] * y[l][2] + W[i * 4 + 3] * y[l][3];
    }
    for (int i = 0; i < NB; i++) {
        double sum = xb[i];
        for (int k = 0; k < i; k++) sum -= Lb[i * NB + k] * xb[k];
        xb[i] = sum * rb[i];
    }
    for (int i = NB - 1; i >= 0; i--) {
        double sum = xb[i];
        for (int k = i + 1; k < NB; k++) sum -= Lb[k * NB + i] * xb[k];
        xb[i] = sum * rb[i];
    }
    for (int l = 0; l < 4; l++) {
        const double *Ll = L + 16 * l, *W = L + CH_W + 28 * l, *r = rd + 4 * l;
        double t[4];
        for (int a = 0; a < 4; a++) {
            double sum = y[l][a];
            for (int i = 0; i < NB; i++) sum -= W[i * 4 + a] * xb[i];
            t[a] = sum;
        }
        for (int a = 3; a >= 0; a--) {
            double sum = t[a];
            for (int k = a + 1; k < 4; k++) sum -= Ll[k * 4 + a] * t[k];
            t[a] = sum * r[a];
            b[LEG[l][a]] = t[a];
        }
    }
    for (int i = 0; i < NB; i++) b[i] = xb[i];
}

/* x' = f(t, x). Returns 0 on a singular mass matrix. */
int am_rhs(am_sim *s, double t, const double *x, double *xdot)
{
    const double *q = x, *u = x + NDOF;
    s->n_rhs++;
    am_mass_forcing(q, u, s->p, s->mf);
    applied(s, t, q, u);
    am_qdot(q, u, xdot);
    double *acc = xdot + NDOF;
    for (int i = 0; i < NDOF; i++) acc[i] = s->mf[NTRI + i] + s->Q[i];
    if (!cholesky(s, s->mf)) return 0;
    chol_solve(s->L, acc);
    return 1;
}

/* Mass matrix (full, row-major) and total generalised force F + Q, for tests and extensions. */
void am_mass_and_force(am_sim *s, double t, const double *x, double *M, double *f)
{
    const double *q = x, *u = x + NDOF;
    am_mass_forcing(q, u, s->p, s->mf);
    applied(s, t, q, u);
    for (int i = 0; i < NDOF; i++)
        for (int j = 0; j <= i; j++) M[i * NDOF + j] = M[j * NDOF + i] = s->mf[i * (i + 1) / 2 + j];
    for (int i = 0; i < NDOF; i++) f[i] = s->mf[NTRI + i] + s->Q[i];
}

/* Finite-difference Jacobian d f / d x (NX x NX, row-major) in one call, for implicit solvers. */
int am_jacobian(am_sim *s, double t, const double *x, double *J)
{
    double f0[NX], f1[NX], xp[NX];
    if (!am_rhs(s, t, x, f0)) return 0;
    memcpy(xp, x, sizeof xp);
    for (int j = 0; j < NX; j++) {
        double h = 1e-7 * (fabs(x[j]) > 1.0 ? fabs(x[j]) : 1.0);
        xp[j] = x[j] + h;
        if (!am_rhs(s, t, xp, f1)) return 0;
        for (int i = 0; i < NX; i++) J[i * NX + j] = (f1[i] - f0[i]) / h;
        xp[j] = x[j];
    }
    return 1;
}

/* ------------------------------------------------------------------ integrators */
/* Classic RK4, n steps of h. Returns steps done (n on success). */
int am_rk4(am_sim *s, double *x, double t, int n, double h)
{
    double k1[NX], k2[NX], k3[NX], k4[NX], y[NX];
    for (int step = 0; step < n; step++) {
        if (!am_rhs(s, t, x, k1)) return step;
        for (int i = 0; i < NX; i++) y[i] = x[i] + 0.5 * h * k1[i];
        if (!am_rhs(s, t + 0.5 * h, y, k2)) return step;
        for (int i = 0; i < NX; i++) y[i] = x[i] + 0.5 * h * k2[i];
        if (!am_rhs(s, t + 0.5 * h, y, k3)) return step;
        for (int i = 0; i < NX; i++) y[i] = x[i] + h * k3[i];
        if (!am_rhs(s, t + h, y, k4)) return step;
        for (int i = 0; i < NX; i++) x[i] += h / 6.0 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
        t += h;
    }
    return n;
}

/* LU with partial pivoting of an n x n row-major matrix (in place), then solves with it. */
static int lu_factor(double *A, int n, int *piv)
{
    for (int c = 0; c < n; c++) {
        int p = c;
        double best = fabs(A[c * n + c]);
        for (int r = c + 1; r < n; r++)
            if (fabs(A[r * n + c]) > best) { best = fabs(A[r * n + c]); p = r; }
        if (best == 0.0) return 0;
        piv[c] = p;
        if (p != c)
            for (int k = 0; k < n; k++) {
                double tmp = A[c * n + k]; A[c * n + k] = A[p * n + k]; A[p * n + k] = tmp;
            }
        double inv = 1.0 / A[c * n + c];
        for (int r = c + 1; r < n; r++) {
            double f = (A[r * n + c] *= inv);
            if (f == 0.0) continue;
            for (int k = c + 1; k < n; k++) A[r * n + k] -= f * A[c * n + k];
        }
    }
    return 1;
}

static void lu_apply(const double *A, int n, const int *piv, double *b)
{
    /* whole rows (multipliers included) were swapped, so apply every interchange first */
    for (int c = 0; c < n; c++)
        if (piv[c] != c) { double tmp = b[c]; b[c] = b[piv[c]]; b[piv[c]] = tmp; }
    for (int c = 0; c < n; c++)
        for (int r = c + 1; r < n; r++) b[r] -= A[r * n + c] * b[c];
    for (int r = n - 1; r >= 0; r--) {
        double sum = b[r];
        for (int k = r + 1; k < n; k++) sum -= A[r * n + k] * b[k];
        b[r] = sum / A[r * n + r];
    }
}

/* The iteration matrix factored along the arrow (see cholesky): per leg the 4 x 4 block's LU and
 * X_l = A_ll^-1 A_lb, A_bl kept; the 7 x 7 Schur complement S = A_bb - sum A_bl X_l factored. Partial
 * pivoting acts within each block only, so where a leg block's pivot is tiny against its entries
 * (possible in principle: the Stribeck slope of the friction can make A indefinite), or where an
 * entry couples two legs (a slope no shipped force has), the whole matrix is factored densely. */
typedef struct {
    double leg[4][16], X[4][28], Abl[4][28], S[NB * NB];
    int pleg[4][4], pS[NB];
    int dense;
    double full[NDOF * NDOF];
    int piv[NDOF];
} am_lu;

static int arrow_factor(const double *A, am_lu *f)
{
    f->dense = 0;
    for (int l = 0; l < 4; l++)
        for (int m = 0; m < 4; m++)
            if (m != l)
                for (int a = 0; a < 4; a++)
                    for (int c = 0; c < 4; c++) f->dense |= A[LEG[l][a] * NDOF + LEG[m][c]] != 0.0;
    for (int i = 0; i < NB; i++)
        for (int j = 0; j < NB; j++) f->S[i * NB + j] = A[i * NDOF + j];
    for (int l = 0; l < 4 && !f->dense; l++) {
        const int *ix = LEG[l];
        double *B = f->leg[l], *X = f->X[l], *Abl = f->Abl[l], scale = 0.0;
        for (int a = 0; a < 4; a++)
            for (int c = 0; c < 4; c++) {
                B[a * 4 + c] = A[ix[a] * NDOF + ix[c]];
                if (fabs(B[a * 4 + c]) > scale) scale = fabs(B[a * 4 + c]);
            }
        if (!lu_factor(B, 4, f->pleg[l])) { f->dense = 1; break; }
        for (int a = 0; a < 4; a++)
            if (!(fabs(B[a * 4 + a]) > 1e-10 * scale)) f->dense = 1;
        if (f->dense) break;
        for (int j = 0; j < NB; j++) {
            double col[4];
            for (int a = 0; a < 4; a++) col[a] = A[ix[a] * NDOF + j];
            lu_apply(B, 4, f->pleg[l], col);
            for (int a = 0; a < 4; a++) X[a * NB + j] = col[a];
        }
        for (int i = 0; i < NB; i++)
            for (int a = 0; a < 4; a++) Abl[i * 4 + a] = A[i * NDOF + ix[a]];
        for (int i = 0; i < NB; i++)
            for (int j = 0; j < NB; j++)
                f->S[i * NB + j] -= Abl[i * 4] * X[j] + Abl[i * 4 + 1] * X[NB + j] + Abl[i * 4 + 2] * X[2 * NB + j]
                                    + Abl[i * 4 + 3] * X[3 * NB + j];
    }
    if (!f->dense && lu_factor(f->S, NB, f->pS)) return 1;
    f->dense = 1;
    memcpy(f->full, A, sizeof f->full);
    return lu_factor(f->full, NDOF, f->piv);
}

static void arrow_apply(const am_lu *f, double *b)
{
    if (f->dense) { lu_apply(f->full, NDOF, f->piv, b); return; }
    double z[4][4], xb[NB];
    for (int i = 0; i < NB; i++) xb[i] = b[i];
    for (int l = 0; l < 4; l++) {
        const double *Abl = f->Abl[l];
        for (int a = 0; a < 4; a++) z[l][a] = b[LEG[l][a]];
        lu_apply(f->leg[l], 4, f->pleg[l], z[l]);
        for (int i = 0; i < NB; i++)
            xb[i] -= Abl[i * 4] * z[l][0] + Abl[i * 4 + 1] * z[l][1] + Abl[i * 4 + 2] * z[l][2] + Abl[i * 4 + 3] * z[l][3];
    }
    lu_apply(f->S, NB, f->pS, xb);
    for (int l = 0; l < 4; l++) {
        const double *X = f->X[l];
        for (int a = 0; a < 4; a++) {
            double sum = z[l][a];
            for (int j = 0; j < NB; j++) sum -= X[a * NB + j] * xb[j];
            b[LEG[l][a]] = sum;
        }
    }
    for (int i = 0; i < NB; i++) b[i] = xb[i];
}

/* Solves A x = b (NDOF x NDOF, row-major, the arrow pattern) in place as the integrators do; returns
 * 0 if singular, 1 along the arrow, 2 after falling back to the dense LU. For the tests. */
int am_arrow_solve(const double *A, double *b)
{
    am_lu f;
    if (!arrow_factor(A, &f)) return 0;
    arrow_apply(&f, b);
    return 1 + f.dense;
}

/* A = M - g D - g^2 K from the last evaluation: D = dQ/du, K = dQ/dq of the springs (on the
 * beta coordinates, whose q' = u). This is the u block of W = I - g J after eliminating the q rows. */
static void iteration_matrix(const am_sim *s, double g, double *A)
{
    for (int i = 0; i < NDOF; i++)
        for (int j = 0; j <= i; j++) {
            double m = s->mf[i * (i + 1) / 2 + j];
            A[i * NDOF + j] = m - g * s->D[i * NDOF + j];
            A[j * NDOF + i] = m - g * s->D[j * NDOF + i];
        }
    for (int j = 0; j < 8; j++) A[(7 + j) * NDOF + 7 + j] -= g * g * s->Kb[j];
}

/* Linearly implicit Euler in the velocities (the velocity-dependent forces, i.e. contact damping,
 * friction and joint damping, are treated implicitly through their analytic Jacobian D):
 *   (M - h D) (u1 - u0) = h (F + Q)(q0, u0),   q1 = q0 + h qdot(q0, u1).
 * Stable for the stiff regularised friction at steps far above the explicit limit. */
int am_implicit_euler(am_sim *s, double *x, double t, int n, double h)
{
    double A[NDOF * NDOF], b[NDOF], qd[NDOF];
    am_lu lu;
    double *q = x, *u = x + NDOF;
    s->want_jac = 1;
    for (int step = 0; step < n; step++) {
        s->n_rhs++;
        am_mass_forcing(q, u, s->p, s->mf);
        applied(s, t, q, u);
        iteration_matrix(s, h, A);
        for (int i = 0; i < NDOF; i++) b[i] = h * (s->mf[NTRI + i] + s->Q[i]);
        for (int j = 0; j < 8; j++) b[7 + j] += h * h * s->Kb[j] * u[7 + j];
        if (!arrow_factor(A, &lu)) { s->want_jac = 0; return step; }
        arrow_apply(&lu, b);
        for (int i = 0; i < NDOF; i++) u[i] += b[i];
        am_qdot(q, u, qd);
        for (int i = 0; i < NDOF; i++) q[i] += h * qd[i];
        t += h;
    }
    s->want_jac = 0;
    return n;
}

/* Solves W k = r for one Rosenbrock stage, W = I - g J with the partial Jacobian J of the last
 * evaluation: q rows dq' = T(q) du, u rows M du' = K dq + D du (K: the springs on beta). Eliminating
 * the q part, (M - g D - g^2 K) ku = Mru + g K rq, kq = rq + g T ku. `lu` is that matrix, factored;
 * Mru is M r_u; rq is r_q (beta rows used). */
static void rosenbrock_stage(const am_lu *lu, const double *Kb, const double *q, double g,
                             const double *Mru, const double *rq, double *kq, double *ku)
{
    double Tk[NDOF];
    memcpy(ku, Mru, NDOF * sizeof(double));
    for (int j = 0; j < 8; j++) ku[7 + j] += g * Kb[j] * rq[7 + j];
    arrow_apply(lu, ku);
    am_qdot(q, ku, Tk);
    for (int i = 0; i < NDOF; i++) kq[i] = rq[i] + g * Tk[i];
}

/* out = M v for M as a packed lower triangle. */
static void mass_times(const double *tri, const double *v, double *out)
{
    memset(out, 0, NDOF * sizeof(double));
    for (int i = 0, k = 0; i < NDOF; i++) {
        double sum = 0.0, vi = v[i];
        for (int j = 0; j < i; j++, k++) { sum += tri[k] * v[j]; out[j] += tri[k] * vi; }
        out[i] += sum + tri[k++] * vi;
    }
}

/* What every Rosenbrock-W step starts with: M, F + Q and their partial Jacobian at x, the iteration
 * matrix for g = gamma h factored into A / piv, and copies of M (packed) and the spring slopes, since
 * the stages' evaluations overwrite the work arrays. Returns 0 on a singular matrix. */
static int rosenbrock_setup(am_sim *s, const double *x, double t, double g, am_lu *lu, double *Mn,
                            double *Kb)
{
    const double *q = x, *u = x + NDOF;
    s->n_rhs++;
    s->want_jac = 1;
    am_mass_forcing(q, u, s->p, s->mf);
    applied(s, t, q, u);
    s->want_jac = 0;
    double A[NDOF * NDOF];
    iteration_matrix(s, g, A);
    if (!arrow_factor(A, lu)) return 0;
    memcpy(Mn, s->mf, NTRI * sizeof(double));
    memcpy(Kb, s->Kb, 8 * sizeof(double));
    return 1;
}

/* One step of the two-stage Rosenbrock-W method ROS2 (Verwer, Spee, Blom, Hundsdorfer 1999),
 * gamma = 1 - 1/sqrt(2):
 *   W k1 = f(y0),  W k2 = f(y0 + h k1) - 2 k1,  y1 = y0 + h (3/2 k1 + 1/2 k2),  W = I - gamma h J.
 * Second order whatever J is (a W-method: the contact stiffness dF/dq is left out of J), L-stable
 * in the parts J does hold exactly (friction, contact and joint damping, springs): the stiff ones.
 * y1 - (y0 + h k1), the embedded first-order solution's difference, is the error estimate (err,
 * filtered).
 * Two evaluations and one 23 x 23 factorisation per step. Returns 0 on a singular matrix. */
static int rosenbrock2_step(am_sim *s, const double *x, double t, double h, double *x1, double *err)
{
    const double g = (1.0 - sqrt(0.5)) * h;
    double Mn[NTRI], Kb[8], Mru[NDOF], rq[NDOF], d[NDOF], y[NX], f1[NX];
    am_lu lu[1];
    double kq1[NDOF], ku1[NDOF], kq2[NDOF], ku2[NDOF];
    const double *q = x, *u = x + NDOF;
    if (!rosenbrock_setup(s, x, t, g, lu, Mn, Kb)) return 0;
    for (int i = 0; i < NDOF; i++) Mru[i] = s->mf[NTRI + i] + s->Q[i];
    am_qdot(q, u, rq);
    rosenbrock_stage(lu, Kb, q, g, Mru, rq, kq1, ku1);
    for (int i = 0; i < NDOF; i++) { y[i] = q[i] + h * kq1[i]; y[NDOF + i] = u[i] + h * ku1[i]; }
    if (!am_rhs(s, t + h, y, f1)) return 0;
    /* r2 = f(y0 + h k1) - 2 k1; its u part enters multiplied by M(y0) */
    for (int i = 0; i < NDOF; i++) { rq[i] = f1[i] - 2.0 * kq1[i]; d[i] = f1[NDOF + i] - 2.0 * ku1[i]; }
    mass_times(Mn, d, Mru);
    rosenbrock_stage(lu, Kb, q, g, Mru, rq, kq2, ku2);
    for (int i = 0; i < NDOF; i++) {
        x1[i] = q[i] + h * (1.5 * kq1[i] + 0.5 * kq2[i]);
        x1[NDOF + i] = u[i] + h * (1.5 * ku1[i] + 0.5 * ku2[i]);
    }
    /* The raw estimate h (k1 + k2) / 2 is large on the stiff modes (the embedded solution is not
     * L-stable), where y1 itself is fine: filter it through W^-1, as Hairer-Wanner's Radau5 does. */
    for (int i = 0; i < NDOF; i++) { rq[i] = 0.5 * h * (kq1[i] + kq2[i]); d[i] = 0.5 * h * (ku1[i] + ku2[i]); }
    mass_times(Mn, d, Mru);
    rosenbrock_stage(lu, Kb, q, g, Mru, rq, err, err + NDOF);
    return 1;
}

/* ROS2 with error control from t0 to t1 exactly: the difference to its first-order embedded
 * solution in the RMS norm of dopri5, and a PI step controller (Gustafsson: factor
 * 0.9 err^-0.35 err_prev^0.2 within [0.2, 5]) because the impacts and the preload's kinks would
 * otherwise cost many rejected steps. h[0] carries the step and h[1] the previous accepted error
 * from call to call. stats[0] accepted, stats[1] rejected. Returns 1 on success, 0 on failure. */
/* The RMS error norm of dopri5: e scaled by atol + rtol max(|x|, |x1|); infinite if x1 is not finite. */
static double error_norm(const double *x, const double *x1, const double *e, double rtol, double atol)
{
    double err = 0.0;
    for (int i = 0; i < NX; i++) {
        double sc = atol + rtol * fmax(fabs(x[i]), fabs(x1[i]));
        if (!isfinite(x1[i])) return INFINITY;
        err += (e[i] / sc) * (e[i] / sc);
    }
    return sqrt(err / NX);
}

typedef int (*rosenbrock_step_fn)(am_sim *, const double *, double, double, double *, double *);

static int rosenbrock_adaptive(rosenbrock_step_fn step, double order, am_sim *s, double *x, double t0,
                               double t1, double *h, double rtol, double atol, long *stats)
{
    double x1[NX], e[NX];
    double t = t0;
    const double ka = 0.7 / order, kb = 0.4 / order; /* PI exponents for the error's order */
    while (t < t1) {
        double hh = h[0];
        int last = 0;
        if (t + hh >= t1 - 1e-15) { hh = t1 - t; last = 1; }
        if (!step(s, x, t, hh, x1, e)) return 0;
        double err = error_norm(x, x1, e, rtol, atol);
        if (err <= 1.0) {
            double e_now = fmax(err, 1e-4);
            double fac = 0.9 * pow(e_now, -ka) * pow(h[1], kb);
            if (fac > 5.0) fac = 5.0;
            if (fac < 0.2) fac = 0.2;
            h[1] = e_now;
            t = last ? t1 : t + hh;
            memcpy(x, x1, sizeof x1);
            stats[0]++;
            if (!last || fac < 1.0) h[0] = hh * fac;
            else if (hh * fac > h[0]) h[0] = hh * fac;
        } else {
            double fac = isfinite(err) ? 0.9 * pow(err, -1.0 / order) : 0.2;
            if (fac < 0.2) fac = 0.2;
            h[0] = hh * fac;
            stats[1]++;
            if (h[0] < 1e-12) return 0;
        }
    }
    return 1;
}

int am_rosenbrock2(am_sim *s, double *x, double t0, double t1, double *h, double rtol, double atol,
                   long *stats)
{
    return rosenbrock_adaptive(rosenbrock2_step, 2.0, s, x, t0, t1, h, rtol, atol, stats);
}

/* ROS34PW2 (Rang, Angermann 2005): a four-stage Rosenbrock-W method of order 3 for ANY W (so the
 * partial Jacobian costs no order), L-stable, stiffly accurate; embedded order 2. In the transformed
 * variables u_i = sum_j Gamma_ij k_j (no Jacobian-vector products):
 *   (I - g J) u_i = g [f(y0 + sum_j At_ij u_j) + sum_j C_ij / h u_j],  g = gamma h,
 *   y1 = y0 + sum_j m_j u_j,
 * with At = A Gamma^-1, C = diag(1/gamma) - Gamma^-1, m = b Gamma^-1 computed from the published
 * A, Gamma, b, b^ (test_sim_model_integrators.py checks order 3 with a wrong Jacobian). Four
 * evaluations and one factorisation per step; the error estimate is filtered as in ROS2 (the
 * embedded method is not L-stable: R^(inf) = -0.48). */
static const double RW_GAMMA = 4.3586652150845900e-01;
static const double RW_AT[4][3] = {{0, 0, 0}, {2.0000000000000004e+00, 0, 0},
                                   {1.4192173174557652e+00, -2.5923221167296980e-01, 0},
                                   {4.1847604823191610e+00, -2.8519201735549600e-01, 2.2942803602790423e+00}};
static const double RW_C[4][3] = {{0, 0, 0}, {-4.5885607205580840e+00, 0, 0},
                                  {-4.1847604823191610e+00, 2.8519201735549600e-01, 0},
                                  {-6.3681792001283600e+00, -6.7956209444668370e+00, 2.8700986043310550e+00}};
static const double RW_ALPHA[4] = {0.0, 8.7173304301691801e-01, 7.3158995778885238e-01, 1.0};
static const double RW_M[4] = {4.1847604823191630e+00, -2.8519201735549543e-01, 2.2942803602790423e+00, 1.0};
static const double RW_E[4] = {2.7774994764797034e-01, -1.4032398951759986e+00, 1.7726301276675511e+00, 0.5};

static int rosw34_step(am_sim *s, const double *x, double t, double h, double *x1, double *err)
{
    const double g = RW_GAMMA * h;
    double Mn[NTRI], Kb[8], Mru[NDOF], rq[NDOF], d[NDOF], y[NX], fy[NX];
    am_lu lu[1];
    double U[4][NX];
    const double *q = x, *u = x + NDOF;
    if (!rosenbrock_setup(s, x, t, g, lu, Mn, Kb)) return 0;
    for (int stage = 0; stage < 4; stage++) {
        if (stage == 0) { /* f(y0): q part T(q) u, u part M f_u = F + Q exactly */
            am_qdot(q, u, rq);
            for (int i = 0; i < NDOF; i++) Mru[i] = s->mf[NTRI + i] + s->Q[i];
        } else {
            double c[3];
            for (int j = 0; j < stage; j++) c[j] = RW_C[stage][j] / h;
            for (int i = 0; i < NX; i++) {
                double acc = x[i];
                for (int j = 0; j < stage; j++) acc += RW_AT[stage][j] * U[j][i];
                y[i] = acc;
            }
            if (!am_rhs(s, t + RW_ALPHA[stage] * h, y, fy)) return 0;
            for (int i = 0; i < NX; i++) {
                double acc = fy[i];
                for (int j = 0; j < stage; j++) acc += c[j] * U[j][i];
                if (i < NDOF) rq[i] = acc; else d[i - NDOF] = acc;
            }
            mass_times(Mn, d, Mru);
        }
        rosenbrock_stage(lu, Kb, q, g, Mru, rq, U[stage], U[stage] + NDOF);
        for (int i = 0; i < NX; i++) U[stage][i] *= g;
    }
    for (int i = 0; i < NX; i++) {
        double acc = x[i], e = 0.0;
        for (int j = 0; j < 4; j++) { acc += RW_M[j] * U[j][i]; e += RW_E[j] * U[j][i]; }
        x1[i] = acc;
        if (i < NDOF) rq[i] = e; else d[i - NDOF] = e;
    }
    mass_times(Mn, d, Mru);
    rosenbrock_stage(lu, Kb, q, g, Mru, rq, err, err + NDOF);
    return 1;
}

/* ROS34PW2 over [t0, t1], except where the control period rather than the error limits the step
 * (free flight, rest, rolling on flat ground: the carried step h[0] spans the whole period): there one
 * ROS2 step over the period, error-controlled to the same tolerance, does at half the cost; if it
 * misses the tolerance the period is redone by ROS34PW2. stats[2] counts the ROS2 periods. */
int am_ros34pw2(am_sim *s, double *x, double t0, double t1, double *h, double rtol, double atol,
                long *stats)
{
    if (h[0] >= t1 - t0) {
        double x1[NX], e[NX];
        if (rosenbrock2_step(s, x, t0, t1 - t0, x1, e) && error_norm(x, x1, e, rtol, atol) <= 1.0) {
            memcpy(x, x1, sizeof x1);
            stats[0]++;
            stats[2]++;
            return 1;
        }
    }
    return rosenbrock_adaptive(rosw34_step, 3.0, s, x, t0, t1, h, rtol, atol, stats);
}

/* Dormand-Prince 5(4) with error control, from t0 to t1 exactly; *h carries the step size from
 * call to call (the motor torques change only between calls). stats[0] accepted, stats[1] rejected.
 * Returns 1 on success, 0 on failure (step underflow or singular mass matrix). */
int am_dopri(am_sim *s, double *x, double t0, double t1, double *h, double rtol, double atol,
             double hmax, long *stats)
{
    static const double c2 = 1.0 / 5, c3 = 3.0 / 10, c4 = 4.0 / 5, c5 = 8.0 / 9;
    static const double a21 = 1.0 / 5;
    static const double a31 = 3.0 / 40, a32 = 9.0 / 40;
    static const double a41 = 44.0 / 45, a42 = -56.0 / 15, a43 = 32.0 / 9;
    static const double a51 = 19372.0 / 6561, a52 = -25360.0 / 2187, a53 = 64448.0 / 6561,
                        a54 = -212.0 / 729;
    static const double a61 = 9017.0 / 3168, a62 = -355.0 / 33, a63 = 46732.0 / 5247, a64 = 49.0 / 176,
                        a65 = -5103.0 / 18656;
    static const double b1 = 35.0 / 384, b3 = 500.0 / 1113, b4 = 125.0 / 192, b5 = -2187.0 / 6784,
                        b6 = 11.0 / 84;
    static const double e1 = 71.0 / 57600, e3 = -71.0 / 16695, e4 = 71.0 / 1920, e5 = -17253.0 / 339200,
                        e6 = 22.0 / 525, e7 = -1.0 / 40;
    double k1[NX], k2[NX], k3[NX], k4[NX], k5[NX], k6[NX], k7[NX], y[NX], yn[NX];
    double t = t0;
    if (!am_rhs(s, t, x, k1)) return 0;
    while (t < t1) {
        double hh = *h;
        if (hh > hmax) hh = hmax;
        int last = 0;
        if (t + hh >= t1 - 1e-15) { hh = t1 - t; last = 1; }
        for (int i = 0; i < NX; i++) y[i] = x[i] + hh * a21 * k1[i];
        if (!am_rhs(s, t + c2 * hh, y, k2)) return 0;
        for (int i = 0; i < NX; i++) y[i] = x[i] + hh * (a31 * k1[i] + a32 * k2[i]);
        if (!am_rhs(s, t + c3 * hh, y, k3)) return 0;
        for (int i = 0; i < NX; i++) y[i] = x[i] + hh * (a41 * k1[i] + a42 * k2[i] + a43 * k3[i]);
        if (!am_rhs(s, t + c4 * hh, y, k4)) return 0;
        for (int i = 0; i < NX; i++)
            y[i] = x[i] + hh * (a51 * k1[i] + a52 * k2[i] + a53 * k3[i] + a54 * k4[i]);
        if (!am_rhs(s, t + c5 * hh, y, k5)) return 0;
        for (int i = 0; i < NX; i++)
            y[i] = x[i] + hh * (a61 * k1[i] + a62 * k2[i] + a63 * k3[i] + a64 * k4[i] + a65 * k5[i]);
        if (!am_rhs(s, t + hh, y, k6)) return 0;
        for (int i = 0; i < NX; i++)
            yn[i] = x[i] + hh * (b1 * k1[i] + b3 * k3[i] + b4 * k4[i] + b5 * k5[i] + b6 * k6[i]);
        if (!am_rhs(s, t + hh, yn, k7)) return 0;
        double err = 0.0;
        for (int i = 0; i < NX; i++) {
            double sc = atol + rtol * fmax(fabs(x[i]), fabs(yn[i]));
            double e = hh * (e1 * k1[i] + e3 * k3[i] + e4 * k4[i] + e5 * k5[i] + e6 * k6[i] + e7 * k7[i]) / sc;
            err += e * e;
        }
        err = sqrt(err / NX);
        double fac = err > 0.0 ? 0.9 * pow(err, -0.2) : 10.0;
        if (fac > 10.0) fac = 10.0;
        if (err <= 1.0) {
            t = last ? t1 : t + hh;
            memcpy(x, yn, sizeof yn);
            memcpy(k1, k7, sizeof k7);
            stats[0]++;
            if (!last || fac < 1.0) *h = hh * fac;
            else if (hh * fac > *h) *h = hh * fac;
        } else {
            if (fac < 0.2) fac = 0.2;
            *h = hh * fac;
            stats[1]++;
            if (*h < 1e-12) return 0;
        }
    }
    return 1;
}

/* ------------------------------------------------------------------ motors and the control loop */
/* The XM430 firmware's loops, compiled: a line-by-line transcription of
 * archimede_driver.motor_model.MotorBank.torque (every operating mode, the velocity-based profile,
 * feedforward, the PWM and current caps, the integrators' anti-windup), so the closed loop and the
 * offline runs step the motors without Python in the loop. test_sim_model_motors.py holds it equal
 * to MotorBank over random register settings. The firmware works on the SHAFT; the model's joint is
 * joint = direction * shaft + offset (mirrored motors, steering offsets), applied in am_run. */
#define AM_MODE_CURRENT 0
#define AM_MODE_VELOCITY 1
#define AM_MODE_POSITION 3
#define AM_MODE_EXTENDED_POSITION 4
#define AM_MODE_CURRENT_BASED_POSITION 5
#define AM_MODE_PWM 16

typedef struct {
    /* the goal side of the control table, SI at the shaft (gains in table units) */
    int mode[8], enabled[8];
    double goal_position[8], goal_velocity[8], profile_velocity[8], profile_acceleration[8];
    double velocity_limit[8], current_limit[8], goal_current[8], goal_duty[8];
    double pos_p[8], pos_i[8], pos_d[8], vel_p[8], vel_i[8], ff1[8], ff2[8];
    double direction[8], offset[8];   /* joint = direction * shaft + offset */
    double stall_torque, stall_current, no_load_speed;
    double rad_per_tick, rad_s_per_unit, duty_per_pwm, control_period;
    /* firmware state */
    double position_trajectory[8], velocity_trajectory[8], accel_trajectory[8], integral[8];
    int was_active[8], last_mode[8];
    /* what the last tick produced, at the shaft */
    double duty[8], torque_cap[8], current[8];
} am_motors;

static double clipd(double x, double bound) { return fmin(fmax(x, -bound), bound); }
static double signd(double x) { return (double)((x > 0.0) - (x < 0.0)); }

/* MotorBank._advance_profile for motor k. */
static void motor_profile(am_motors *m, int k, int is_pos, int is_vel, double dt)
{
    double vmax = m->profile_velocity[k] > 0.0 ? m->profile_velocity[k] : INFINITY;
    vmax = fmin(vmax, m->velocity_limit[k]);
    double amax = m->profile_acceleration[k] > 0.0 ? m->profile_acceleration[k] : INFINITY;
    double v_prev = m->velocity_trajectory[k];
    int unlimited = m->profile_velocity[k] <= 0.0;
    double err = m->goal_position[k] - m->position_trajectory[k];
    double a_dt = (isfinite(amax) ? amax : 0.0) * dt;
    double braking = INFINITY;
    if (isfinite(amax) && a_dt > 0.0) braking = (sqrt(0.25 + 2.0 * fabs(err) / (a_dt * dt)) - 0.5) * a_dt;
    double v_want = signd(err) * fmin(fmin(vmax, braking), fabs(err) / dt);
    double v_new = v_prev + clipd(v_want - v_prev, amax * dt);
    double p_new = m->position_trajectory[k] + v_new * dt;
    int overshoot = signd(m->goal_position[k] - p_new) == -signd(err);
    if (overshoot || err == 0.0 || unlimited) { p_new = m->goal_position[k]; v_new = 0.0; }
    double goal_v = clipd(m->goal_velocity[k], m->velocity_limit[k]);
    double v_vel = v_prev + clipd(goal_v - v_prev, amax * dt);
    if (is_pos) m->position_trajectory[k] = p_new;
    m->velocity_trajectory[k] = is_pos ? v_new : (is_vel ? v_vel : 0.0);
    m->accel_trajectory[k] = (m->velocity_trajectory[k] - v_prev) / dt;
}

/* One firmware tick of every motor at shaft positions pos and velocities vel: MotorBank.torque.
 * Leaves the PWM duty, torque cap and current in m (zero for a motor with torque off). */
void am_motor_duty(am_motors *m, const double *pos, const double *vel, double dt)
{
    const double cp = m->control_period, kt = m->stall_torque / m->stall_current;
    for (int k = 0; k < 8; k++) {
        int mode = m->mode[k], active = m->enabled[k] != 0;
        int changed = mode != m->last_mode[k];
        m->last_mode[k] = mode;
        if (active && (!m->was_active[k] || changed)) {
            m->position_trajectory[k] = pos[k];
            m->velocity_trajectory[k] = vel[k];
            m->integral[k] = 0.0;
        }
        m->was_active[k] = active;
        int is_pos = mode == AM_MODE_POSITION || mode == AM_MODE_EXTENDED_POSITION
                     || mode == AM_MODE_CURRENT_BASED_POSITION;
        int is_vel = mode == AM_MODE_VELOCITY;
        motor_profile(m, k, is_pos, is_vel, dt);
        double e_ticks = (m->position_trajectory[k] - pos[k]) / m->rad_per_tick;
        double de_ticks = (m->velocity_trajectory[k] - vel[k]) / m->rad_per_tick * cp;
        if (is_pos && active) m->integral[k] = m->integral[k] + m->pos_i[k] / 65536.0 * e_ticks * (dt / cp);
        double v_traj_units = m->velocity_trajectory[k] / m->rad_s_per_unit;
        double pos_pwm = m->pos_p[k] / 128.0 * e_ticks + m->integral[k] + m->pos_d[k] / 16.0 * de_ticks
                         + m->ff1[k] / 4.0 * v_traj_units * cp
                         + m->ff2[k] / 4.0 * m->accel_trajectory[k] / m->rad_s_per_unit * (cp * cp);
        double e_vel = (m->velocity_trajectory[k] - vel[k]) / m->rad_s_per_unit;
        if (is_vel && active) m->integral[k] = m->integral[k] + m->vel_i[k] / 65536.0 * e_vel * (dt / cp);
        double vel_pwm = m->vel_p[k] / 128.0 * e_vel + m->integral[k];
        double duty = 0.0;
        if (is_pos) duty = pos_pwm * m->duty_per_pwm;
        if (is_vel) duty = vel_pwm * m->duty_per_pwm;
        if (mode == AM_MODE_CURRENT) duty = m->goal_current[k] / m->stall_current + vel[k] / m->no_load_speed;
        if (mode == AM_MODE_PWM) duty = m->goal_duty[k];
        double cap = fmin(fabs(m->goal_duty[k]), 1.0);
        int saturated = fabs(duty) > cap;
        duty = clipd(duty, cap);
        if (saturated) m->integral[k] = clipd(m->integral[k], cap / m->duty_per_pwm);
        int current_mode = mode == AM_MODE_CURRENT || mode == AM_MODE_CURRENT_BASED_POSITION;
        double amp_cap = current_mode ? fmin(m->current_limit[k], fabs(m->goal_current[k]))
                                      : m->current_limit[k];
        double tau_cap = amp_cap * kt;
        double tau = clipd(m->stall_torque * (duty - vel[k] / m->no_load_speed), tau_cap);
        if (!active) tau = 0.0;
        m->duty[k] = active ? duty : 0.0;
        m->torque_cap[k] = active ? tau_cap : 0.0;
        m->current[k] = tau / kt;
    }
}

/* n control periods of the motor loop: each period one firmware tick on the shafts (from the joints:
 * shaft = direction * (joint - offset)), its duty held (with the direction's sign) while `method`
 * integrates the period (0 dopri5, 1 implicit Euler, 2 RK4, 3 ROS2, 4 ROS34PW2) with `sub` fixed steps
 * or the adaptive controller. Stores the state after every period in out (n x NX) and the contact
 * count in contacts, unless they are NULL (the closed loop only needs the last state). Returns the
 * number of periods completed; x holds the state after them. */
int am_run(am_sim *s, am_motors *m, double *x, double t0, int n, double period, int method, int sub,
           double rtol, double atol, double *h, long *stats, double *out, double *contacts)
{
    double pos[8], vel[8];
    for (int k = 0; k < n; k++) {
        double t = t0 + k * period;
        for (int j = 0; j < 8; j++) {
            pos[j] = m->direction[j] * (x[15 + j] - m->offset[j]);
            vel[j] = m->direction[j] * x[NDOF + 15 + j];
        }
        am_motor_duty(m, pos, vel, period);
        for (int j = 0; j < 8; j++) {
            s->duty[j] = m->direction[j] * m->duty[j];
            s->tau_cap[j] = m->torque_cap[j];
        }
        int ok;
        switch (method) {
        case 0: ok = am_dopri(s, x, t, t + period, h, rtol, atol, 1e9, stats); break;
        case 1: ok = am_implicit_euler(s, x, t, sub, period / sub) == sub; break;
        case 3: ok = am_rosenbrock2(s, x, t, t + period, h, rtol, atol, stats); break;
        case 4: ok = am_ros34pw2(s, x, t, t + period, h, rtol, atol, stats); break;
        default: ok = am_rk4(s, x, t, sub, period / sub) == sub; break;
        }
        if (!ok) return k;
        for (int i = 0; i < NX; i++) if (!isfinite(x[i])) return k;
        if (out) memcpy(out + (long)k * NX, x, NX * sizeof(double));
        if (contacts) contacts[k] = s->n_contacts;
    }
    return n;
}

int am_sizeof_motors(void) { return (int)sizeof(am_motors); }

/* Outputs at many states: G, B_l, B_r positions (9 per state). */
void am_points_many(const double *p, const double *X, int n, double *out)
{
    for (int i = 0; i < n; i++) am_points(X + (long)i * NX, p, out + 9L * i);
}

int am_sizeof_sim(void) { return (int)sizeof(am_sim); }
