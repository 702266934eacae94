/* Independent blocks of an OCP QP solved as separate QPs (gpmpc.ocp.qp.riccati, split with fixed stage matrices): the
 * QP's HPIPM-layout fields are gathered into one small QP per block, each solved by its own riccati solver (its own
 * interior-point iterations: a block whose bounds are inactive converges in its own few iterations instead of
 * iterating with the slowest block), and the solutions scattered back. Exact: the blocks share no variable and no
 * constraint, and every block meeting the tolerances makes the whole QP meet them (max-norm residuals, and the
 * complementarity average of the whole is at most the largest block's). The blocks' structure is checked on every
 * change of the stage matrices: a QP whose matrices couple two blocks is not solved (status 7).
 *
 * Same interface as riccati_ipm.c (create, bind, solve, free); the gather and scatter maps are built by the caller. */
#include "riccati_ipm.h" /* the field indices and bits (compiled with the block solvers' sizes; none used here) */

typedef int (*split_solve_fn)(void *solver, unsigned int fields, int *iter, double *obj);

/* the stage matrices whose change triggers the check of the entries between blocks */
#define CHECK_BITS ((1u << I_A) | (1u << I_B) | (1u << I_S) | (1u << I_Q) | (1u << I_R) | (1u << INDEX_BIT))

typedef struct {
    int K, n_check;
    void **sub;            /* K block solvers */
    split_solve_fn *solve; /* their solve functions */
    double *src[N_IN];     /* the full input fields (bound by gp_split_bind) */
    double *dst[N_OUT];    /* the full output fields */
    double **bin;          /* [f * K + b]: block b's input field f */
    const int **gmap;      /* [f * K + b]: full-field position of each entry of bin */
    const int *glen;       /* [f * K + b]: entries */
    double **bout;         /* [o * K + b]: block b's output field o */
    const int **smap;      /* [o * K + b]: full-field position of each entry of bout */
    const int *slen;
    const int *check_field; /* n_check (field, position) pairs of the matrix entries between blocks (must be 0) */
    const int *check_pos;
} gp_split;

gp_split *gp_split_create(int K, void **sub, split_solve_fn *solve, double **bin, const int **gmap, const int *glen,
                          double **bout, const int **smap, const int *slen, int n_check, const int *check_field,
                          const int *check_pos) {
    gp_split *s = calloc(1, sizeof(gp_split));
    if (!s) return NULL;
    s->K = K; s->sub = sub; s->solve = solve;
    s->bin = bin; s->gmap = gmap; s->glen = glen; s->bout = bout; s->smap = smap; s->slen = slen;
    s->n_check = n_check; s->check_field = check_field; s->check_pos = check_pos;
    return s;
}

void gp_split_free(gp_split *s) { free(s); }

/* the full QP's arrays (as riccati_ipm.c's gp_ric_bind; the index arrays are not needed) */
void gp_split_bind(gp_split *s, double **in, int **idx, double **out) {
    (void)idx;
    for (int f = 0; f < N_IN; f++) s->src[f] = in[f];
    for (int o = 0; o < N_OUT; o++) s->dst[o] = out[o];
}

/* worst of two statuses of riccati_ipm.c: 6 (x_0 not fixed), 3, 2, 1 (not solved) before 5 (inaccurate) before 0 */
static int worse(int a, int b) {
    static const int rank[8] = {0, 3, 4, 5, 0, 1, 6, 7};
    int ra = a >= 0 && a < 8 ? rank[a] : 7, rb = b >= 0 && b < 8 ? rank[b] : 7;
    return rb > ra ? b : a;
}

/* fields: as gp_ric_solve's. Returns the worst block status (7: the stage matrices couple two blocks, nothing
 * solved); iter: the most iterations of a block; obj: the sum of the blocks' objectives. */
int gp_split_solve(gp_split *s, unsigned int fields, int *iter, double *obj) {
    *iter = 0;
    *obj = 0.0;
    unsigned changed = fields & (1u << INDEX_BIT) ? ~0u : fields;
    if (changed & (1u << GUESS_BIT)) changed |= 1u << I_u0; /* the guess bit is x0's: the guess is x0 and u0 */
    if (changed & CHECK_BITS)
        for (int c = 0; c < s->n_check; c++)
            if (s->src[s->check_field[c]][s->check_pos[c]] != 0.0) return 7;
    for (int f = 0; f < N_IN; f++) {
        if (!(changed & (1u << f))) continue;
        const double *src = s->src[f];
        for (int b = 0; b < s->K; b++) {
            const int k = f * s->K + b, *map = s->gmap[k];
            double *dst = s->bin[k];
            for (int j = 0; j < s->glen[k]; j++) dst[j] = src[map[j]];
        }
    }
    int status = 0;
    for (int b = 0; b < s->K; b++) {
        int it = 0;
        double ob = 0.0;
        status = worse(status, s->solve[b](s->sub[b], fields, &it, &ob));
        if (it > *iter) *iter = it;
        *obj += ob;
    }
    for (int o = 0; o < N_OUT; o++) {
        double *dst = s->dst[o];
        for (int b = 0; b < s->K; b++) {
            const int k = o * s->K + b, *map = s->smap[k];
            const double *src = s->bout[k];
            for (int j = 0; j < s->slen[k]; j++) dst[map[j]] = src[j];
        }
    }
    return status;
}
