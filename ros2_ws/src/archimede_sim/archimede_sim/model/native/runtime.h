/* What the runtime's parts share (native/runtime.c compiles them as one unit).
 *
 * State x = [q (NDOF), u (NDOF)]. Joint order: beta fl1 fl2 fr1 fr2 rl1 rl2 rr1 rr2 (q[7..14]),
 * steer fl fr rl rr (q[15..18]), wheel spin fl fr rl rr (q[19..22]). The sizes, the generated
 * functions (am_mass_forcing_kinematics, am_qdot, am_wheel_kinematics, ...) and the structs shared
 * with Python (am_sim, am_motors, am_solver) are in the generated am_model.h (archimede_sim.layout).
 */
#ifndef AM_RUNTIME_H
#define AM_RUNTIME_H
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "am_model.h"
#include "s_spring.h"

/* The extensions (archimede_sim.extensions): generalised forces, given the model's spring numbers
 * (m0, k, f: 8 each, joint order) and ground numbers (kg, cg, sigma); and the contact hook, which
 * may turn the geometric penetration into the ground's share of it (a compliance in series). */
void am_extensions(double t, const double *q, const double *u, const double *ep, const double *m0,
                   const double *k_spring, const double *sharpness, double kg, double cg, double sigma,
                   double *Q, double *D, double *Kb);
double am_contact_penetration(const double *ep, double pen, double kg, double sigma, double *dpen);

/* terrain.c: the grid under a point and the height range under a wheel */
static double terrain_depth(const am_sim *s, const double *P, double *n, double idx, double idy);
static double local_zrange(const am_sim *s, double x, double y, double r, double *zmin);

/* contact.c: one wheel's contact arcs and their friction, added to s->Q (and s->D) */
static void wheel_contact(am_sim *s, int wheel, const double *wk, const double *u);

/* linalg.c: solves along the mass matrix's arrow pattern */
#define NB 7 /* base speeds 0..6 */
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
static int cholesky(am_sim *s, const double *tri);
static void chol_solve(const double *L, double *b);
static int arrow_factor(const double *A, am_lu *f);
static void arrow_apply(const am_lu *f, double *b);

/* forces.c: the right-hand side */
static void applied(am_sim *s, double t, const double *q, const double *u);
int am_rhs(am_sim *s, double t, const double *x, double *xdot);

/* integrators.c: one control period, the entries am_run takes (archimede_sim.integrators.TABLE) */
typedef int (*am_period_fn)(am_sim *s, double *x, double t0, double t1, const am_solver *c);
#endif
