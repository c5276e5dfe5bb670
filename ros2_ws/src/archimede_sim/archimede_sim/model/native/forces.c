/* The right-hand side: applied forces, x' = f(t, x), the mass matrix and the Jacobian. */
#include "runtime.h"

/* Generalised forces besides M and F: springs, motors, contact, extensions. Fills s->Q (and s->D).
 * Reads the wheel kinematics at q from s->wk, which am_mass_forcing_kinematics computed with M and F. */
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
        double slope = s->stall_torque[k] / s->no_load_speed[k];
        double t = s->stall_torque[k] * s->duty[k] - slope * u[j];
        if (t > cap) t = cap;
        else if (t < -cap) t = -cap;
        else if (s->want_jac) s->D[j * NDOF + j] -= slope;
        s->Q[j] += t;
    }
    s->n_contacts = 0;
    for (int w = 0; w < 4; w++) wheel_contact(s, w, s->wk + w * NWK, u);
    am_extensions(t, q, u, s->ep, s->m0, s->k_spring, s->sharpness, s->kg, s->cg, s->sigma, s->Q,
                  s->want_jac ? s->D : NULL, s->want_jac ? s->Kb : NULL);
}

/* x' = f(t, x). Returns 0 on a singular mass matrix. */
int am_rhs(am_sim *s, double t, const double *x, double *xdot)
{
    const double *q = x, *u = x + NDOF;
    s->n_rhs++;
    am_mass_forcing_kinematics(q, u, s->p, s->mf, s->wk);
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
    am_mass_forcing_kinematics(q, u, s->p, s->mf, s->wk);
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

/* Outputs at many states: G, B_l, B_r positions (9 per state). */
void am_points_many(const double *p, const double *X, int n, double *out)
{
    for (int i = 0; i < n; i++) am_points(X + (long)i * NX, p, out + 9L * i);
}
