/* Structured linear algebra: the mass matrix and the iteration matrix are arrows. */
#include "runtime.h"

/* M(q), and with it the stiff integrators' iteration matrix, is an arrow: each leg's four speeds
 * (beta_1, beta_2, steer, wheel) couple only with themselves and with the seven base speeds (G's
 * velocity, the chassis rates, the bogie rate), never with another leg's; contact, friction, motors
 * and extensions keep that pattern (a wheel's contact point depends on the base, the bogie and its
 * own leg). With the legs eliminated first neither Cholesky nor LU fills in: four 4 x 4 blocks and a
 * 7 x 7 Schur complement, about a third of the dense work in fixed-size loops the compiler unrolls.
 * test_sim_model_dynamics.py holds the pattern and these solves to numpy's. */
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
