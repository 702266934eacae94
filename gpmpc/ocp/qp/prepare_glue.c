/* The preparation phase of gpmpc.ocp.rti.RTISolver in one C call (gpmpc.ocp.native_prepare), compiled beside
 * native_glue.c. It does what RTISolver.prepare's numpy path does after the reference checks, with the same
 * floating-point operations in the same order (additions, subtractions, products and comparisons of the same
 * operands; only the finiteness test looks at every entry instead of their sum):
 *   shift:   zb = z[perm_z], yb = y[perm_y]            (or plain copies when shift is 0)
 *   stage:   the fused CasADi stage function on (xb, ub, params) into prep; status 1 when some entry is not finite
 *            (or the function reports a failure)
 *   lin:     Ax[pos_jac] = lin_jac, l_dyn = u_dyn = c                                   (eq. 3.13)
 *   margin:  m = min(max(m, 0), cap), l_xb = xmin + m[1:], u_xb = xmax - m[1:]
 *   cost:    qx = ref[:N] negQ, qN = negP ref[N]                                        (eq. 3.14)
 *   gn:      Px[gn_pos] = gn_base + H[gn_src], qx += g[:, :nx], qN += gN, qu = g[:, nx:] (eq. 3.15)
 *   path:    Ax[pos_h] = J (each copy), l_h = h_lo - d, u_h = h_hi - d
 *   qp:      the QP back end's gather of q, Px, Ax into its stage blocks (gp_glue_prepare).
 * The cost is written on status 1 too (as the numpy path does); nothing after it. Every array is the caller's,
 * bound once by gp_prep_create. */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

typedef long long prep_int; /* casadi_int of the generated code */
typedef int (*prep_stage_fn)(const double **arg, double **res, prep_int *iw, double *w, int mem);
typedef struct glue glue;
void gp_glue_prepare(glue *g, int which);

/* the arrays, in the order gpmpc.ocp.native_prepare passes them */
enum { P_Z, P_ZB, P_Y, P_YB, P_REF, P_NEGQ, P_NEGP, P_QX, P_QN, P_QU, P_PREP, P_AX, P_LINJAC, P_LINC, P_LDYN,
       P_UDYN, P_PX, P_GNBASE, P_GNH, P_GNG, P_GNGN, P_MARG, P_MCAP, P_XMIN, P_XMAX, P_LXB, P_UXB, P_HD, P_HJ,
       P_HLO, P_HHI, P_LH, P_UH, P_NDOUBLE };
enum { PI_PERMZ, PI_PERMY, PI_POSJAC, PI_GNPOS, PI_GNSRC, PI_POSH, PI_NINT };
/* sizes: n, m, N, nx, nu, n_prep, n_jac, n_gn, nh, n_posh (copies of the path rows), which (gp_glue_prepare bits),
 * and the parts present (0/1): lin, margin, gn, path */
enum { PS_NV, PS_M, PS_N, PS_NX, PS_NU, PS_PREP, PS_JAC, PS_GN, PS_NH, PS_POSH, PS_WHICH, PS_LIN, PS_MARGIN, PS_GNON,
       PS_PATH, PS_NSIZE };

typedef struct {
    double *d[P_NDOUBLE];
    int *i[PI_NINT];
    int s[PS_NSIZE];
    prep_stage_fn fn; /* NULL: no stage function (nothing to linearise) */
    const double **arg;
    double **res;
    prep_int *iw;
    double *w;
    glue *qp; /* NULL: the caller sends the QP data */
} prep;

void gp_prep_free(prep *p) {
    if (!p) return;
    free(p->arg);
    free(p->res);
    free(p->iw);
    free(p->w);
    free(p);
}

/* fn_args / fn_res: the stage function's input and output arrays (n_in / n_out of them); sz: its work sizes
 * (arg, res, iw, w) as the generated <name>_work reports them */
prep *gp_prep_create(double **d, int **idx, int *sizes, void *fn, double **fn_args, int n_in, double **fn_res,
                     int n_out, prep_int *sz, void *qp) {
    prep *p = calloc(1, sizeof(prep));
    if (!p) return NULL;
    memcpy(p->d, d, sizeof(p->d));
    memcpy(p->i, idx, sizeof(p->i));
    memcpy(p->s, sizes, sizeof(p->s));
    p->fn = (prep_stage_fn)fn;
    p->qp = (glue *)qp;
    if (p->fn) {
        size_t na = sz[0] > n_in ? (size_t)sz[0] : (size_t)n_in, nr = sz[1] > n_out ? (size_t)sz[1] : (size_t)n_out;
        p->arg = calloc(na, sizeof(double *));
        p->res = calloc(nr, sizeof(double *));
        p->iw = calloc((size_t)sz[2] + 1, sizeof(prep_int));
        p->w = calloc((size_t)sz[3] + 1, sizeof(double));
        if (!p->arg || !p->res || !p->iw || !p->w) {
            gp_prep_free(p);
            return NULL;
        }
        for (int k = 0; k < n_in; k++) p->arg[k] = fn_args[k];
        for (int k = 0; k < n_out; k++) p->res[k] = fn_res[k];
    }
    return p;
}

/* 1 when no entry is inf or nan: no exponent field all ones (integer tests, which the compiler vectorises) */
static int all_finite(const double *v, int n) {
    const uint64_t exp_mask = 0x7ff0000000000000ULL;
    uint64_t bad = 0;
    for (int k = 0; k < n; k++) {
        uint64_t b;
        memcpy(&b, v + k, sizeof b);
        bad |= (b & exp_mask) == exp_mask;
    }
    return bad == 0;
}

static void gather(double *out, const double *src, const int *idx, int n) {
    for (int j = 0; j < n; j++) out[j] = src[idx[j]];
}

/* qx = ref[:N] negQ (row i: sum_k ref[i, k] negQ[k, :]), qN = negP ref[N] */
static void cost_gradient(prep *p) {
    double **d = p->d;
    const int N = p->s[PS_N], nx = p->s[PS_NX];
    const double *ref = d[P_REF], *Q = d[P_NEGQ], *P = d[P_NEGP];
    for (int i = 0; i < N; i++)
        for (int j = 0; j < nx; j++) {
            double acc = 0.0;
            for (int k = 0; k < nx; k++) acc += ref[i * nx + k] * Q[k * nx + j];
            d[P_QX][i * nx + j] = acc;
        }
    for (int j = 0; j < nx; j++) {
        double acc = 0.0;
        for (int k = 0; k < nx; k++) acc += P[j * nx + k] * ref[N * nx + k];
        d[P_QN][j] = acc;
    }
}

/* 0: prepared; 1: the stage outputs are not finite (the cost gradient written, nothing else) */
int gp_prep_run(prep *p, int shift) {
    double **d = p->d;
    const int *s = p->s;
    const int N = s[PS_N], nx = s[PS_NX], nu = s[PS_NU], nz = nx + nu;
    if (shift) {
        gather(d[P_ZB], d[P_Z], p->i[PI_PERMZ], s[PS_NV]);
        gather(d[P_YB], d[P_Y], p->i[PI_PERMY], s[PS_M]);
    } else {
        memcpy(d[P_ZB], d[P_Z], sizeof(double) * s[PS_NV]);
        memcpy(d[P_YB], d[P_Y], sizeof(double) * s[PS_M]);
    }
    int finite = 1;
    if (p->fn) {
        /* a failed evaluation (non-zero return) counts as a non-finite linearisation: the step keeps its plan */
        finite = p->fn(p->arg, p->res, p->iw, p->w, 0) == 0 && all_finite(d[P_PREP], s[PS_PREP]);
    }
    if (finite && s[PS_LIN]) {
        const int *pos = p->i[PI_POSJAC];
        const double *jac = d[P_LINJAC];
        for (int k = 0; k < s[PS_JAC]; k++) d[P_AX][pos[k]] = jac[k];
        memcpy(d[P_LDYN], d[P_LINC], sizeof(double) * N * nx);
        memcpy(d[P_UDYN], d[P_LINC], sizeof(double) * N * nx);
    }
    if (finite && s[PS_MARGIN]) {
        double *m = d[P_MARG];
        const double *cap = d[P_MCAP];
        for (int k = 0; k < (N + 1) * nx; k++) {
            double v = m[k] < 0.0 ? 0.0 : m[k];
            m[k] = v > cap[k] ? cap[k] : v;
        }
        for (int k = 0; k < N * nx; k++) {
            d[P_LXB][k] = d[P_XMIN][k] + m[nx + k];
            d[P_UXB][k] = d[P_XMAX][k] - m[nx + k];
        }
    }
    cost_gradient(p);
    if (!finite) return 1;
    if (s[PS_GNON]) {
        const int *pos = p->i[PI_GNPOS], *src = p->i[PI_GNSRC];
        const double *base = d[P_GNBASE], *H = d[P_GNH], *g = d[P_GNG];
        for (int k = 0; k < s[PS_GN]; k++) d[P_PX][pos[k]] = base[k] + H[src[k]];
        for (int i = 0; i < N; i++) {
            for (int j = 0; j < nx; j++) d[P_QX][i * nx + j] += g[i * nz + j];
            for (int j = 0; j < nu; j++) d[P_QU][i * nu + j] = g[i * nz + nx + j];
        }
        for (int j = 0; j < nx; j++) d[P_QN][j] += d[P_GNGN][j];
    }
    if (s[PS_PATH]) {
        const int nJ = N * s[PS_NH] * nz, nd = N * s[PS_NH];
        for (int c = 0; c < s[PS_POSH]; c++) {
            const int *pos = p->i[PI_POSH] + c * nJ;
            for (int k = 0; k < nJ; k++) d[P_AX][pos[k]] = d[P_HJ][k];
        }
        for (int k = 0; k < nd; k++) {
            d[P_LH][k] = d[P_HLO][k] - d[P_HD][k];
            d[P_UH][k] = d[P_HHI][k] - d[P_HD][k];
        }
    }
    if (p->qp) gp_glue_prepare(p->qp, s[PS_WHICH]);
    return 0;
}
