/* The data movement of the RTI phases in one C call each, for gpmpc.ocp.qp.hpipm_native (compiled into the HPIPM C
 * layer and into the riccati solver). It does exactly what the adapter's numpy path does, in the same floating-point
 * operations (gathers, copies and multiplications by the signs 0, +1, -1, which are exact):
 *   gp_glue_prepare:  Ax -> A_group = Ax[mat_idx] * mat_sign;  Px -> Q_group = Px[hess_idx], l2 = Zl;
 *                     q -> q_group = q[grad_idx], l1 = zl  (Ax, Px, q copied first into arrays with a trailing 0);
 *   gp_glue_feedback: lu = [l; u] (refused when some l > u), b_group = lu[bnd_idx] with non-finite entries 0 and
 *                     their mask 0, the primal guess copied from xg, the solve, z = out[z_idx], y = s1 out[i1] +
 *                     s2 out[i2].
 * Every array is the caller's (bound once by gp_glue_create); the slack rows of soft constraints stay in Python. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

typedef int (*glue_solve_fn)(void *solver, unsigned int fields, int *iter, double *obj);

/* the arrays, in the order gpmpc.ocp.qp.native_glue passes them */
enum { G_L, G_U, G_LU, G_B_GROUP, G_MASK, G_XG, G_X0, G_U0, G_OUT, G_Z, G_S1, G_S2, G_Y,
       G_AXC, G_AX, G_MAT_SIGN, G_A_GROUP, G_PXC, G_PX, G_Q_GROUP, G_ZL, G_L2, G_QC, G_Q, G_QG, G_ZLIN, G_L1, G_NDOUBLE };
enum { GI_BND, GI_Z, GI_I1, GI_I2, GI_MAT, GI_HESS, GI_GRAD, GI_NINT };
/* sizes: m (rows), n_bnd (bound entries), nb_dyn (leading dynamics entries, no mask), nX, nU, n_z; nnz(A), n_mat
 * (A_group), nnz(P), n_hess (Q_group), n (variables), n_grad (q_group), n_sl (slacks) */
enum { S_M, S_BND, S_DYN, S_NX, S_NU, S_Z, S_NNZA, S_MAT, S_NNZP, S_HESS, S_NV, S_GRAD, S_SL, S_N };

typedef struct {
    double *d[G_NDOUBLE];
    int *i[GI_NINT];
    int s[S_N];
} glue;

glue *gp_glue_create(double **d, int **idx, int *sizes) {
    glue *g = malloc(sizeof(glue));
    if (!g) return NULL;
    memcpy(g->d, d, sizeof(g->d));
    memcpy(g->i, idx, sizeof(g->i));
    memcpy(g->s, sizes, sizeof(g->s));
    return g;
}

void gp_glue_free(glue *g) { free(g); }

/* which: bit 0 q, bit 1 Px, bit 2 Ax (those the caller changed) */
void gp_glue_prepare(glue *g, int which) {
    double **d = g->d;
    if (which & 4) {
        memcpy(d[G_AX], d[G_AXC], sizeof(double) * g->s[S_NNZA]);
        const int *k = g->i[GI_MAT];
        for (int j = 0; j < g->s[S_MAT]; j++) d[G_A_GROUP][j] = d[G_AX][k[j]] * d[G_MAT_SIGN][j];
    }
    if (which & 2) {
        memcpy(d[G_PX], d[G_PXC], sizeof(double) * g->s[S_NNZP]);
        const int *k = g->i[GI_HESS];
        for (int j = 0; j < g->s[S_HESS]; j++) d[G_Q_GROUP][j] = d[G_PX][k[j]];
        memcpy(d[G_L2], d[G_ZL], sizeof(double) * g->s[S_SL]);
    }
    if (which & 1) {
        memcpy(d[G_Q], d[G_QC], sizeof(double) * g->s[S_NV]);
        const int *k = g->i[GI_GRAD];
        for (int j = 0; j < g->s[S_GRAD]; j++) d[G_QG][j] = d[G_Q][k[j]];
        memcpy(d[G_L1], d[G_ZLIN], sizeof(double) * g->s[S_SL]);
    }
}

/* Returns the solver's status, or -1 (nothing solved) when some l > u. guess: copy the primal guess first. */
int gp_glue_feedback(glue *g, glue_solve_fn solve, void *solver, unsigned int fields, int guess, int *iter,
                     double *obj) {
    double **d = g->d;
    const int m = g->s[S_M], nb = g->s[S_BND], ndyn = g->s[S_DYN];
    const double *l = d[G_L], *u = d[G_U];
    for (int r = 0; r < m; r++)
        if (l[r] > u[r]) return -1;
    double *lu = d[G_LU];
    memcpy(lu, l, sizeof(double) * m);
    memcpy(lu + m, u, sizeof(double) * m);
    const int *bi = g->i[GI_BND];
    double *bg = d[G_B_GROUP], *mask = d[G_MASK];
    for (int j = 0; j < nb; j++) {
        double v = lu[bi[j]];
        int fin = isfinite(v);
        bg[j] = fin ? v : 0.0;
        if (j >= ndyn) mask[j - ndyn] = fin ? 1.0 : 0.0;
    }
    if (guess) {
        memcpy(d[G_X0], d[G_XG], sizeof(double) * g->s[S_NX]);
        memcpy(d[G_U0], d[G_XG] + g->s[S_NX], sizeof(double) * g->s[S_NU]);
    }
    int status = solve(solver, fields, iter, obj);
    const double *out = d[G_OUT];
    const int *zi = g->i[GI_Z], *i1 = g->i[GI_I1], *i2 = g->i[GI_I2];
    for (int j = 0; j < g->s[S_Z]; j++) d[G_Z][j] = out[zi[j]];
    const double *s1 = d[G_S1], *s2 = d[G_S2];
    double *y = d[G_Y];
    for (int r = 0; r < m; r++) {
        double a = out[i1[r]] * s1[r];
        double b = s2[r] * out[i2[r]];
        y[r] = a + b;
    }
    return status;
}
