/* The integrators over one control period, on the analytic partial Jacobian. */
#include "runtime.h"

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
        am_mass_forcing_kinematics(q, u, s->p, s->mf, s->wk);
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
    am_mass_forcing_kinematics(q, u, s->p, s->mf, s->wk);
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

/* Four-stage Rosenbrock methods in the transformed variables u_i = sum_j Gamma_ij k_j (no
 * Jacobian-vector products):
 *   (I - g J) u_i = g [f(y0 + sum_j At_ij u_j) + sum_j C_ij / h u_j],  g = gamma h,
 *   y1 = y0 + sum_j m_j u_j,  error y1 - y1^ = sum_j e_j u_j,
 * with At = A Gamma^-1, C = diag(1/gamma) - Gamma^-1, m = b Gamma^-1, e = (b - b^) Gamma^-1 from the
 * published A, Gamma, b, b^. One factorisation a step; the error estimate is filtered as in ROS2.
 * `reuse` marks a method whose last stage is evaluated where the third is (At's last two rows
 * equal): three evaluations a step instead of four. */
typedef struct {
    double gamma, At[4][3], C[4][3], alpha[4], m[4], e[4];
    int reuse;
} rw4_tableau;

/* ROS34PW2 (Rang, Angermann 2005): a Rosenbrock-W method of order 3 for ANY W (so the partial
 * Jacobian costs no order), L-stable, stiffly accurate; embedded order 2, R^(inf) = -0.48 (hence the
 * filtered estimate). test_sim_model_integrators.py checks order 3 with the partial Jacobian. Four
 * evaluations a step. */
static const rw4_tableau ROS34PW2 = {
    4.3586652150845900e-01,
    {{0, 0, 0}, {2.0000000000000004e+00, 0, 0}, {1.4192173174557652e+00, -2.5923221167296980e-01, 0},
     {4.1847604823191610e+00, -2.8519201735549600e-01, 2.2942803602790423e+00}},
    {{0, 0, 0}, {-4.5885607205580840e+00, 0, 0}, {-4.1847604823191610e+00, 2.8519201735549600e-01, 0},
     {-6.3681792001283600e+00, -6.7956209444668370e+00, 2.8700986043310550e+00}},
    {0.0, 8.7173304301691801e-01, 7.3158995778885238e-01, 1.0},
    {4.1847604823191630e+00, -2.8519201735549543e-01, 2.2942803602790423e+00, 1.0},
    {2.7774994764797034e-01, -1.4032398951759986e+00, 1.7726301276675511e+00, 0.5},
    0};

/* Van Veldhuizen's D-stable method (1984; Hairer and Wanner II, Section IV.7, Table 7.2, as their
 * ros4 code): a Kaps-Rentrop method of order 4 with an embedded order 3, gamma = 0.2257, A(89.5
 * degrees)-stable, |R(inf)| = 0.24. Not a W-method: its order holds for the exact Jacobian, and with
 * the partial one here (the contact stiffness, dM/dq left out) it converges like an order-2 pair at
 * tight tolerances (test_sim_model_integrators.py); at loose ones it follows the legs' ringing far
 * better per step than ROS34PW2 (docs/sim-model.md). a3 = a4 and a43 = 0, so stages 3 and 4 share one
 * evaluation: three a step. Coefficients from the construction of Table 7.2 (b3 = 0, alpha2 =
 * 2 gamma, eq. 7.22 for alpha3, E4 = -1.355958941201148), transformed as above. */
static const rw4_tableau VELDD4 = {
    0.22570811482256822,
    {{0, 0, 0}, {2.0, 0, 0}, {4.81223436269544, 4.578146956747843, 0},
     {4.81223436269544, 4.578146956747843, 0}},
    {{0, 0, 0}, {-5.333333333333334, 0, 0}, {6.1005296788482575, 1.8047367973784303, 0},
     {-2.5405154566347545, -9.443746328915214, -1.988471753215991}},
    {0.0, 0.45141622964513645, 0.8755928946018456, 0.8755928946018456},
    {4.28933925465454, 5.036098482851416, 0.6085736420673902, 1.3559589412011464},
    {2.175672787531755, 2.9509112225757397, -0.7859744544887424, -1.3559589412011483},
    1};

static inline int rw4_step(const rw4_tableau *c, am_sim *s, const double *x, double t, double h, double *x1,
                           double *err)
{
    const double g = c->gamma * h;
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
            double cc[3];
            for (int j = 0; j < stage; j++) cc[j] = c->C[stage][j] / h;
            if (!(c->reuse && stage == 3)) {
                for (int i = 0; i < NX; i++) {
                    double acc = x[i];
                    for (int j = 0; j < stage; j++) acc += c->At[stage][j] * U[j][i];
                    y[i] = acc;
                }
                if (!am_rhs(s, t + c->alpha[stage] * h, y, fy)) return 0;
            }
            for (int i = 0; i < NX; i++) {
                double acc = fy[i];
                for (int j = 0; j < stage; j++) acc += cc[j] * U[j][i];
                if (i < NDOF) rq[i] = acc; else d[i - NDOF] = acc;
            }
            mass_times(Mn, d, Mru);
        }
        rosenbrock_stage(lu, Kb, q, g, Mru, rq, U[stage], U[stage] + NDOF);
        for (int i = 0; i < NX; i++) U[stage][i] *= g;
    }
    for (int i = 0; i < NX; i++) {
        double acc = x[i], e = 0.0;
        for (int j = 0; j < 4; j++) { acc += c->m[j] * U[j][i]; e += c->e[j] * U[j][i]; }
        x1[i] = acc;
        if (i < NDOF) rq[i] = e; else d[i - NDOF] = e;
    }
    mass_times(Mn, d, Mru);
    rosenbrock_stage(lu, Kb, q, g, Mru, rq, err, err + NDOF);
    return 1;
}

static int ros34pw2_step(am_sim *s, const double *x, double t, double h, double *x1, double *err)
{
    return rw4_step(&ROS34PW2, s, x, t, h, x1, err);
}

static int veldd4_step(am_sim *s, const double *x, double t, double h, double *x1, double *err)
{
    return rw4_step(&VELDD4, s, x, t, h, x1, err);
}

/* A four-stage method over [t0, t1], except where the control period rather than the error limits
 * the step (free flight, rest, rolling on flat ground: the carried step h[0] spans the whole period):
 * there one ROS2 step over the period, error-controlled to the same tolerance, does at half the cost;
 * if it misses the tolerance the period is redone by the four-stage method. stats[2] counts the ROS2
 * periods. */
static int four_stage_period(rosenbrock_step_fn step, double order, am_sim *s, double *x, double t0,
                             double t1, double *h, double rtol, double atol, long *stats)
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
    return rosenbrock_adaptive(step, order, s, x, t0, t1, h, rtol, atol, stats);
}

int am_ros34pw2(am_sim *s, double *x, double t0, double t1, double *h, double rtol, double atol,
                long *stats)
{
    return four_stage_period(ros34pw2_step, 3.0, s, x, t0, t1, h, rtol, atol, stats);
}

int am_rosenbrock4(am_sim *s, double *x, double t0, double t1, double *h, double rtol, double atol,
                   long *stats)
{
    return four_stage_period(veldd4_step, 4.0, s, x, t0, t1, h, rtol, atol, stats);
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

/* ------------------------------------------------------------------ one control period */
/* Each integrator's entry: advance x from t0 to t1 with the settings in c (fixed-step methods c->sub
 * steps of c->step, adaptive ones error-controlled, carrying c->h between calls). The integrator
 * table (archimede_sim.integrators.TABLE) names them; am_run takes one as a pointer. Each returns 1
 * on success. */
int am_period_dopri5(am_sim *s, double *x, double t0, double t1, const am_solver *c)
{
    return am_dopri(s, x, t0, t1, c->h, c->rtol, c->atol, 1e9, c->stats);
}

int am_period_implicit_euler(am_sim *s, double *x, double t0, double t1, const am_solver *c)
{
    (void)t1;
    return am_implicit_euler(s, x, t0, c->sub, c->step) == c->sub;
}

int am_period_rk4(am_sim *s, double *x, double t0, double t1, const am_solver *c)
{
    (void)t1;
    return am_rk4(s, x, t0, c->sub, c->step) == c->sub;
}

int am_period_rosenbrock2(am_sim *s, double *x, double t0, double t1, const am_solver *c)
{
    return am_rosenbrock2(s, x, t0, t1, c->h, c->rtol, c->atol, c->stats);
}

int am_period_ros34pw2(am_sim *s, double *x, double t0, double t1, const am_solver *c)
{
    return am_ros34pw2(s, x, t0, t1, c->h, c->rtol, c->atol, c->stats);
}

int am_period_rosenbrock4(am_sim *s, double *x, double t0, double t1, const am_solver *c)
{
    return am_rosenbrock4(s, x, t0, t1, c->h, c->rtol, c->atol, c->stats);
}
