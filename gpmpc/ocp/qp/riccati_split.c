/* Independent blocks of an OCP QP solved as separate QPs (gpmpc.ocp.qp.riccati, split with fixed stage matrices): the
 * QP's HPIPM-layout fields are gathered into one small QP per block, each solved by its own riccati solver (its own
 * interior-point iterations: a block whose bounds are inactive converges in its own few iterations instead of
 * iterating with the slowest block), and the solutions scattered back. Exact: the blocks share no variable and no
 * constraint, and every block meeting the tolerances makes the whole QP meet them (max-norm residuals, and the
 * complementarity average of the whole is at most the largest block's). The blocks' structure is checked on every
 * change of the stage matrices: a QP whose matrices couple two blocks is not solved (status 7).
 *
 * Same interface as riccati_ipm.c (create, bind, solve, free); the gather and scatter maps are built by the caller. */
#include <stdlib.h>
#include <string.h>

typedef int (*split_solve_fn)(void *solver, unsigned int fields, int *iter, double *obj);

/* the bit of each input field in `fields` (hpipm_fields.py: bit k = input k), the primal-guess and index bits */
enum { SP_GUESS_FIELD = 26, SP_U0_FIELD = 27, SP_INDEX_BIT = 31 };

typedef struct {
    int K, n_in, n_out, n_check;
    void **sub;            /* K block solvers */
    split_solve_fn *solve; /* their solve functions */
    double **src;          /* n_in full input fields (bound by gp_split_bind) */
    double **dst;          /* n_out full output fields */
    double **bin;          /* [f * K + b]: block b's input field f */
    const int **gmap;      /* [f * K + b]: full-field position of each entry of bin */
    const int *glen;       /* [f * K + b]: entries */
    double **bout;         /* [o * K + b]: block b's output field o */
    const int **smap;      /* [o * K + b]: full-field position of each entry of bout */
    const int *slen;
    const int *check_field; /* n_check (field, position) pairs of the matrix entries between blocks (must be 0) */
    const int *check_pos;
    const unsigned *check_bits; /* fields whose change triggers the check */
} gp_split;

gp_split *gp_split_create(int K, int n_in, int n_out, void **sub, split_solve_fn *solve, double **bin,
                          const int **gmap, const int *glen, double **bout, const int **smap, const int *slen,
                          int n_check, const int *check_field, const int *check_pos, const unsigned *check_bits) {
    gp_split *s = calloc(1, sizeof(gp_split));
    if (!s) return NULL;
    s->src = calloc((size_t)n_in, sizeof(double *));
    s->dst = calloc((size_t)n_out, sizeof(double *));
    if (!s->src || !s->dst) {
        free(s->src); free(s->dst); free(s);
        return NULL;
    }
    s->K = K; s->n_in = n_in; s->n_out = n_out; s->sub = sub; s->solve = solve;
    s->bin = bin; s->gmap = gmap; s->glen = glen; s->bout = bout; s->smap = smap; s->slen = slen;
    s->n_check = n_check; s->check_field = check_field; s->check_pos = check_pos; s->check_bits = check_bits;
    return s;
}

void gp_split_free(gp_split *s) {
    if (!s) return;
    free(s->src);
    free(s->dst);
    free(s);
}

/* the full QP's arrays (as riccati_ipm.c's gp_ric_bind; the index arrays are not needed) */
void gp_split_bind(gp_split *s, double **in, int **idx, double **out) {
    (void)idx;
    for (int f = 0; f < s->n_in; f++) s->src[f] = in[f];
    for (int o = 0; o < s->n_out; o++) s->dst[o] = out[o];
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
    unsigned changed = fields & (1u << SP_INDEX_BIT) ? ~0u : fields;
    if (changed & (1u << SP_GUESS_FIELD)) changed |= 1u << SP_U0_FIELD; /* the guess is x0 and u0 */
    if (changed & *s->check_bits)
        for (int c = 0; c < s->n_check; c++)
            if (s->src[s->check_field[c]][s->check_pos[c]] != 0.0) return 7;
    for (int f = 0; f < s->n_in; f++) {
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
    for (int o = 0; o < s->n_out; o++) {
        double *dst = s->dst[o];
        for (int b = 0; b < s->K; b++) {
            const int k = o * s->K + b, *map = s->smap[k];
            const double *src = s->bout[k];
            for (int j = 0; j < s->slen[k]; j++) dst[map[j]] = src[j];
        }
    }
    return status;
}
