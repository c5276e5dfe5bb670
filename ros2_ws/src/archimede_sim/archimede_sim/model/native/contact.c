/* Wheel-terrain contact and its friction. */
#include "runtime.h"

#define MAX_RIM 1440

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
