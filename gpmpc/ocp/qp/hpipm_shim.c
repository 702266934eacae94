/* Thin C layer over HPIPM's OCP QP interior-point solver (the libhpipm shipped with CasADi), for
 * gpmpc.ocp.qp.hpipm_native. One call per solve: every stage's data is read from caller-owned, stage-stacked
 * arrays bound once (gp_hpipm_bind), written into HPIPM's QP, solved, and the solution written back.
 *
 * HPIPM's OCP QP (stage k = 0..N, nu[N] = 0):
 *   min sum_k 0.5 [u; x]' [R S; S' Q] [u; x] + r' u + q' x + 0.5 Zl sl^2 + zl' sl + 0.5 Zu su^2 + zu' su
 *   s.t. x_{k+1} = A_k x_k + B_k u_k + b_k,  lbu <= u[idxbu] <= ubu,  lbx <= x[idxbx] <= ubx,  lg <= C x + D u <= ug,
 *        the constraints idxs (into [bu, bx, g] of the stage) softened by sl, su >= 0.
 * Matrices are column-major; S is (nu, nx). Only pointers and ints cross this interface: HPIPM's structs are opaque
 * blocks sized by its *_strsize / *_memsize functions. */
#include <stdlib.h>
#include <string.h>

typedef size_t hpipm_size_t;

hpipm_size_t d_ocp_qp_dim_strsize(void);
hpipm_size_t d_ocp_qp_dim_memsize(int N);
void d_ocp_qp_dim_create(int N, void *dim, void *mem);
/* this HPIPM (CasADi 3.7/3.8) has one slack count ns per stage; idxs says which constraints are soft */
void d_ocp_qp_dim_set_all(int *nx, int *nu, int *nbx, int *nbu, int *ng, int *ns, void *dim);
hpipm_size_t d_ocp_qp_strsize(void);
hpipm_size_t d_ocp_qp_memsize(void *dim);
void d_ocp_qp_create(void *dim, void *qp, void *mem);
hpipm_size_t d_ocp_qp_sol_strsize(void);
hpipm_size_t d_ocp_qp_sol_memsize(void *dim);
void d_ocp_qp_sol_create(void *dim, void *sol, void *mem);
hpipm_size_t d_ocp_qp_ipm_arg_strsize(void);
hpipm_size_t d_ocp_qp_ipm_arg_memsize(void *dim);
void d_ocp_qp_ipm_arg_create(void *dim, void *arg, void *mem);
void d_ocp_qp_ipm_arg_set_default(int mode, void *arg);
void d_ocp_qp_ipm_arg_set_iter_max(int *v, void *arg);
void d_ocp_qp_ipm_arg_set_tol_stat(double *v, void *arg);
void d_ocp_qp_ipm_arg_set_tol_eq(double *v, void *arg);
void d_ocp_qp_ipm_arg_set_tol_ineq(double *v, void *arg);
void d_ocp_qp_ipm_arg_set_tol_comp(double *v, void *arg);
void d_ocp_qp_ipm_arg_set_warm_start(int *v, void *arg);
void d_ocp_qp_ipm_arg_set_pred_corr(int *v, void *arg);
void d_ocp_qp_ipm_arg_set_ric_alg(int *v, void *arg);
hpipm_size_t d_ocp_qp_ipm_ws_strsize(void);
hpipm_size_t d_ocp_qp_ipm_ws_memsize(void *dim, void *arg);
void d_ocp_qp_ipm_ws_create(void *dim, void *arg, void *ws, void *mem);
void d_ocp_qp_ipm_solve(void *qp, void *sol, void *arg, void *ws);
void d_ocp_qp_ipm_get_status(void *ws, int *status);
void d_ocp_qp_ipm_get_iter(void *ws, int *iter);
void d_ocp_qp_ipm_get_obj(void *ws, double *obj);

#define QP_SETTERS(X) X(A) X(B) X(b) X(Q) X(S) X(R) X(q) X(r) X(lbx) X(ubx) X(lbu) X(ubu) X(C) X(D) X(lg) X(ug) \
    X(Zl) X(Zu) X(zl) X(zu) X(lbx_mask) X(ubx_mask) X(lbu_mask) X(ubu_mask) X(lg_mask) X(ug_mask)
#define DECL_SET(f) void d_ocp_qp_set_##f(int stage, double *v, void *qp);
QP_SETTERS(DECL_SET)
void d_ocp_qp_set_idxbx(int stage, int *v, void *qp);
void d_ocp_qp_set_idxbu(int stage, int *v, void *qp);
void d_ocp_qp_set_idxs(int stage, int *v, void *qp);
void d_ocp_qp_set_lls(int stage, double *v, void *qp);
void d_ocp_qp_set_lus(int stage, double *v, void *qp);
#define SOL_FIELDS(X) X(x) X(u) X(sl) X(su) X(pi) X(lam_lbx) X(lam_ubx) X(lam_lbu) X(lam_ubu) X(lam_lg) X(lam_ug) \
    X(lam_ls) X(lam_us)
#define DECL_GET(f) void d_ocp_qp_sol_get_##f(int stage, void *sol, double *v);
SOL_FIELDS(DECL_GET)
void d_ocp_qp_sol_set_x(int stage, double *v, void *sol);
void d_ocp_qp_sol_set_u(int stage, double *v, void *sol);

/* input arrays (stage-stacked, in this order), index arrays, output arrays */
enum { I_A, I_B, I_b, I_Q, I_S, I_R, I_q, I_r, I_lbx, I_ubx, I_lbu, I_ubu, I_C, I_D, I_lg, I_ug, I_Zl, I_Zu, I_zl,
       I_zu, I_lbx_mask, I_ubx_mask, I_lbu_mask, I_ubu_mask, I_lg_mask, I_ug_mask, I_x0, I_u0, N_IN };
enum { J_idxbx, J_idxbu, J_idxs, N_IDX };
enum { O_x, O_u, O_sl, O_su, O_pi, O_lam_lbx, O_lam_ubx, O_lam_lbu, O_lam_ubu, O_lam_lg, O_lam_ug, O_lam_ls,
       O_lam_us, N_OUT };

typedef struct {
    int N;
    int *nx, *nu, *nbx, *nbu, *ng, *ns;
    void *dim, *qp, *sol, *arg, *ws;
    void *blocks[16];
    int nblocks;
    double *in[N_IN];
    int *idx[N_IDX];
    double *out[N_OUT];
    double *slack_zero;
    int warm_start, iter_max, warm_iter_max; /* configured warm_start, iter_max and the cap of a warm_start 2 try */
} gp_hpipm;

static void *aligned(gp_hpipm *h, hpipm_size_t size) {
    void *p = NULL;
    if (posix_memalign(&p, 64, size ? size : 64) != 0) return NULL;
    memset(p, 0, size ? size : 64);
    h->blocks[h->nblocks++] = p;
    return p;
}

void gp_hpipm_free(gp_hpipm *h) {
    if (!h) return;
    for (int k = 0; k < h->nblocks; k++) free(h->blocks[k]);
    free(h);
}

/* dims: 7 arrays of N+1 ints (nx, nu, nbx, nbu, ng, nsbx, nsg: soft x bounds and soft general constraints per
 * stage; HPIPM gets ns = nsbx + nsg and the idxs of gp_hpipm_solve). opts_i: mode, iter_max, warm_start, pred_corr,
 * ric_alg (-1: the mode's), warm_iter_max (iterations of a warm_start 2 solve before it restarts from the primal
 * guess alone); opts_d: tol_stat, tol_eq, tol_ineq, tol_comp.
 * Returns NULL on allocation failure. */
gp_hpipm *gp_hpipm_create(int N, const int *nx, const int *nu, const int *nbx, const int *nbu, const int *ng,
                          const int *nsbx, const int *nsg, const int *opts_i, const double *opts_d) {
    gp_hpipm *h = calloc(1, sizeof(gp_hpipm));
    if (!h) return NULL;
    h->N = N;
    int *ints = aligned(h, sizeof(int) * 6 * (N + 1));
    if (!ints) { gp_hpipm_free(h); return NULL; }
    h->nx = ints; h->nu = ints + (N + 1); h->nbx = ints + 2 * (N + 1); h->nbu = ints + 3 * (N + 1);
    h->ng = ints + 4 * (N + 1); h->ns = ints + 5 * (N + 1);
    int max_ns = 1;
    for (int k = 0; k <= N; k++) {
        h->nx[k] = nx[k]; h->nu[k] = nu[k]; h->nbx[k] = nbx[k]; h->nbu[k] = nbu[k]; h->ng[k] = ng[k];
        h->ns[k] = nsbx[k] + nsg[k];
        if (h->ns[k] > max_ns) max_ns = h->ns[k];
    }
    h->slack_zero = aligned(h, sizeof(double) * max_ns);
    h->dim = aligned(h, d_ocp_qp_dim_strsize());
    void *dim_mem = aligned(h, d_ocp_qp_dim_memsize(N));
    if (!h->dim || !dim_mem || !h->slack_zero) { gp_hpipm_free(h); return NULL; }
    d_ocp_qp_dim_create(N, h->dim, dim_mem);
    d_ocp_qp_dim_set_all(h->nx, h->nu, h->nbx, h->nbu, h->ng, h->ns, h->dim);
    h->qp = aligned(h, d_ocp_qp_strsize());
    void *qp_mem = aligned(h, d_ocp_qp_memsize(h->dim));
    h->sol = aligned(h, d_ocp_qp_sol_strsize());
    void *sol_mem = aligned(h, d_ocp_qp_sol_memsize(h->dim));
    h->arg = aligned(h, d_ocp_qp_ipm_arg_strsize());
    void *arg_mem = aligned(h, d_ocp_qp_ipm_arg_memsize(h->dim));
    if (!h->qp || !qp_mem || !h->sol || !sol_mem || !h->arg || !arg_mem) { gp_hpipm_free(h); return NULL; }
    d_ocp_qp_create(h->dim, h->qp, qp_mem);
    d_ocp_qp_sol_create(h->dim, h->sol, sol_mem);
    d_ocp_qp_ipm_arg_create(h->dim, h->arg, arg_mem);
    d_ocp_qp_ipm_arg_set_default(opts_i[0], h->arg);
    int v;
    double d;
    v = opts_i[1]; d_ocp_qp_ipm_arg_set_iter_max(&v, h->arg);
    h->warm_start = opts_i[2]; h->iter_max = opts_i[1]; h->warm_iter_max = opts_i[5];
    v = opts_i[2]; d_ocp_qp_ipm_arg_set_warm_start(&v, h->arg);
    v = opts_i[3]; d_ocp_qp_ipm_arg_set_pred_corr(&v, h->arg);
    if (opts_i[4] >= 0) { v = opts_i[4]; d_ocp_qp_ipm_arg_set_ric_alg(&v, h->arg); }
    d = opts_d[0]; d_ocp_qp_ipm_arg_set_tol_stat(&d, h->arg);
    d = opts_d[1]; d_ocp_qp_ipm_arg_set_tol_eq(&d, h->arg);
    d = opts_d[2]; d_ocp_qp_ipm_arg_set_tol_ineq(&d, h->arg);
    d = opts_d[3]; d_ocp_qp_ipm_arg_set_tol_comp(&d, h->arg);
    h->ws = aligned(h, d_ocp_qp_ipm_ws_strsize());
    void *ws_mem = aligned(h, d_ocp_qp_ipm_ws_memsize(h->dim, h->arg));
    if (!h->ws || !ws_mem) { gp_hpipm_free(h); return NULL; }
    d_ocp_qp_ipm_ws_create(h->dim, h->arg, h->ws, ws_mem);
    return h;
}

void gp_hpipm_bind(gp_hpipm *h, double **in, int **idx, double **out) {
    for (int k = 0; k < N_IN; k++) h->in[k] = in[k];
    for (int k = 0; k < N_IDX; k++) h->idx[k] = idx[k];
    for (int k = 0; k < N_OUT; k++) h->out[k] = out[k];
}

/* per-stage size of input field f at stage k */
static int in_size(const gp_hpipm *h, int f, int k) {
    int N = h->N, nx = h->nx[k], nu = h->nu[k], nx1 = k < N ? h->nx[k + 1] : 0;
    switch (f) {
    case I_A: return k < N ? nx1 * nx : 0;
    case I_B: return k < N ? nx1 * nu : 0;
    case I_b: return nx1;
    case I_Q: return nx * nx;
    case I_S: return nu * nx;
    case I_R: return nu * nu;
    case I_q: case I_x0: return nx;
    case I_r: case I_u0: return nu;
    case I_lbx: case I_ubx: case I_lbx_mask: case I_ubx_mask: return h->nbx[k];
    case I_lbu: case I_ubu: case I_lbu_mask: case I_ubu_mask: return h->nbu[k];
    case I_C: return h->ng[k] * nx;
    case I_D: return h->ng[k] * nu;
    case I_lg: case I_ug: case I_lg_mask: case I_ug_mask: return h->ng[k];
    default: return h->ns[k]; /* Zl Zu zl zu */
    }
}

static int out_size(const gp_hpipm *h, int f, int k) {
    switch (f) {
    case O_x: return h->nx[k];
    case O_u: return h->nu[k];
    case O_pi: return k < h->N ? h->nx[k + 1] : 0;
    case O_lam_lbx: case O_lam_ubx: return h->nbx[k];
    case O_lam_lbu: case O_lam_ubu: return h->nbu[k];
    case O_lam_lg: case O_lam_ug: return h->ng[k];
    default: return h->ns[k];
    }
}

typedef void (*setter)(int, double *, void *);
static const setter SETTERS[N_IN - 2] = {
    d_ocp_qp_set_A, d_ocp_qp_set_B, d_ocp_qp_set_b, d_ocp_qp_set_Q, d_ocp_qp_set_S, d_ocp_qp_set_R, d_ocp_qp_set_q,
    d_ocp_qp_set_r, d_ocp_qp_set_lbx, d_ocp_qp_set_ubx, d_ocp_qp_set_lbu, d_ocp_qp_set_ubu, d_ocp_qp_set_C,
    d_ocp_qp_set_D, d_ocp_qp_set_lg, d_ocp_qp_set_ug, d_ocp_qp_set_Zl, d_ocp_qp_set_Zu, d_ocp_qp_set_zl,
    d_ocp_qp_set_zu, d_ocp_qp_set_lbx_mask, d_ocp_qp_set_ubx_mask, d_ocp_qp_set_lbu_mask, d_ocp_qp_set_ubu_mask,
    d_ocp_qp_set_lg_mask, d_ocp_qp_set_ug_mask};
typedef void (*getter)(int, void *, double *);
static const getter GETTERS[N_OUT] = {
    d_ocp_qp_sol_get_x, d_ocp_qp_sol_get_u, d_ocp_qp_sol_get_sl, d_ocp_qp_sol_get_su, d_ocp_qp_sol_get_pi,
    d_ocp_qp_sol_get_lam_lbx, d_ocp_qp_sol_get_lam_ubx, d_ocp_qp_sol_get_lam_lbu, d_ocp_qp_sol_get_lam_ubu,
    d_ocp_qp_sol_get_lam_lg, d_ocp_qp_sol_get_lam_ug, d_ocp_qp_sol_get_lam_ls, d_ocp_qp_sol_get_lam_us};

static void set_primal_guess(gp_hpipm *h) {
    double *px = h->in[I_x0], *pu = h->in[I_u0];
    for (int k = 0; k <= h->N; k++) {
        d_ocp_qp_sol_set_x(k, px, h->sol);
        if (h->nu[k]) d_ocp_qp_sol_set_u(k, pu, h->sol);
        px += h->nx[k]; pu += h->nu[k];
    }
}

static void set_ints(gp_hpipm *h, int warm_start, int iter_max) {
    d_ocp_qp_ipm_arg_set_warm_start(&warm_start, h->arg);
    d_ocp_qp_ipm_arg_set_iter_max(&iter_max, h->arg);
}

/* fields: bit f set = copy input field f into the QP (indices set at the first call with bit 31);
 * bit N_IN - 2 (x0/u0) set = primal guess from the x0/u0 arrays; bit 30 set = with warm_start 2, ignore the
 * stored multipliers for this solve (primal guess only). A warm_start 2 solve that fails within warm_iter_max
 * iterations is repeated from the primal guess alone (iter counts both). Returns HPIPM's status; iter and obj out. */
int gp_hpipm_solve(gp_hpipm *h, unsigned int fields, int *iter, double *obj) {
    int N = h->N;
    for (int f = 0; f < N_IN - 2; f++) {
        if (!(fields & (1u << f))) continue;
        double *p = h->in[f];
        for (int k = 0; k <= N; k++) {
            int n = in_size(h, f, k);
            if (n > 0) SETTERS[f](k, p, h->qp);
            p += n;
        }
    }
    if (fields & (1u << 31)) {
        int *px = h->idx[J_idxbx], *pu = h->idx[J_idxbu], *ps = h->idx[J_idxs];
        for (int k = 0; k <= N; k++) {
            if (h->nbx[k]) d_ocp_qp_set_idxbx(k, px, h->qp);
            if (h->nbu[k]) d_ocp_qp_set_idxbu(k, pu, h->qp);
            if (h->ns[k]) {
                d_ocp_qp_set_idxs(k, ps, h->qp);
                d_ocp_qp_set_lls(k, h->slack_zero, h->qp);
                d_ocp_qp_set_lus(k, h->slack_zero, h->qp);
            }
            px += h->nbx[k]; pu += h->nbu[k]; ps += h->ns[k];
        }
    }
    int guess = (fields & (1u << (N_IN - 2))) != 0;
    if (guess) set_primal_guess(h);
    int status = -1, it = 0;
    /* bit 30: no multiplier guess this time (after a failed or first solve the stored ones are not usable) */
    int dual = h->warm_start > 1 && !(fields & (1u << 30));
    if (h->warm_start > 1 && !dual) set_ints(h, 1, h->iter_max);
    else if (dual) set_ints(h, 2, h->warm_iter_max);
    d_ocp_qp_ipm_solve(h->qp, h->sol, h->arg, h->ws);
    d_ocp_qp_ipm_get_status(h->ws, &status);
    d_ocp_qp_ipm_get_iter(h->ws, iter);
    if (dual && status != 0) { /* the old multipliers did not help: restart from the primal guess only */
        if (guess) set_primal_guess(h);
        set_ints(h, guess ? 1 : 0, h->iter_max);
        d_ocp_qp_ipm_solve(h->qp, h->sol, h->arg, h->ws);
        it = *iter;
    }
    set_ints(h, h->warm_start, h->iter_max);
    d_ocp_qp_ipm_get_status(h->ws, &status);
    d_ocp_qp_ipm_get_iter(h->ws, iter);
    *iter += it;
    d_ocp_qp_ipm_get_obj(h->ws, obj);
    for (int f = 0; f < N_OUT; f++) {
        double *p = h->out[f];
        for (int k = 0; k <= N; k++) {
            int n = out_size(h, f, k);
            if (n > 0) GETTERS[f](k, h->sol, p);
            p += n;
        }
    }
    return status;
}
