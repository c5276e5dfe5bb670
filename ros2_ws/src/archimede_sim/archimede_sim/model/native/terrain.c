/* Terrain: the height grid under the wheels (archimede_sim.terrain builds it). */
#include "runtime.h"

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
