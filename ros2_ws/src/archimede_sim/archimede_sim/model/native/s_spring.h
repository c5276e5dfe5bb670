/* The S-structure spring law, eq. (1) of the paper, written once: the compiled runtime (forces.c) and
 * every extension (pasted into their prelude by archimede_sim.extensions) call this one function.
 *
 *   tau(beta) = -(2 m0 / pi) atan(f beta) - k beta     (restoring torque on the module joint)
 *
 * m0 [N m] is the preload, f [1/rad] its sharpness, k [N m/rad] the linear stiffness. Returns tau
 * and writes d tau / d beta to *slope (for the stiff integrators' Jacobian). */
#ifndef AM_S_SPRING_H
#define AM_S_SPRING_H
#include <math.h>

static inline double am_s_spring(double m0, double k, double f, double beta, double *slope)
{
    const double a = 2.0 * m0 / M_PI, fb = f * beta;
    *slope = -a * f / (1.0 + fb * fb) - k;
    return -a * atan(fb) - k * beta;
}
#endif
