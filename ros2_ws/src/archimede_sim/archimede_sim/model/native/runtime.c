/* The compiled runtime of the Archimede model: everything one integration step needs besides the
 * generated M(q), F(q, u) and wheel kinematics, so that no Python runs inside a control period.
 *
 * Why one translation unit of several files: each part has one job and is read on its own, but the
 * hot path crosses them at every rim sample and evaluation (the contact calls the terrain look-up,
 * the integrators the right-hand side and the arrow solves), so they are compiled together and the
 * compiler inlines across them as it did when they were one file.
 *
 *   terrain.c      the grid: depth of a point along the terrain normal, height range under a wheel
 *   contact.c      rim-sampled wheel-terrain contact (Kelvin-Voigt) and Makkar friction
 *   linalg.c       Cholesky and LU along the mass matrix's arrow pattern
 *   forces.c       springs, motor torques, contact, extensions; x' = f(t, x) and its companions
 *   integrators.c  RK4, implicit Euler, ROS2, ROS34PW2, Dormand-Prince; each one's period entry
 *   motors.c       the motors' firmware (am_motor_duty) and am_run, the loop that steps chunks
 *   layout.c       the structs' field offsets, for the Python binding's check
 */
#include "runtime.h"

#include "terrain.c"
#include "contact.c"
#include "linalg.c"
#include "forces.c"
#include "integrators.c"
#include "motors.c"
#include "layout.c"
