/* Shared definitions of the riccati QP solver (riccati_ipm.c: the interior-point method, riccati_lq.c: the Riccati
 * recursion of its Newton systems, riccati_io.c: data in and out): the compile-time sizes, the field layout of the
 * bound arrays, the solver state and the small dense kernels. */
#ifndef GPMPC_RICCATI_IPM_H
#define GPMPC_RICCATI_IPM_H
#include <math.h>
#include <stdlib.h>
#include <string.h>

#if !defined(NN) || !defined(NX) || !defined(NU) || !defined(NG) || !defined(SOFTX) || !defined(SOFTG)
#error "compile with -DNN -DNX -DNU -DNG -DSOFTX -DSOFTG"
#endif
#define NW (NU + NX)      /* stage variables w = [u; x] */
#define NC (NU + NX + NG) /* constraint rows per stage: u box, x box, path rows */
#define NR ((NN + 1) * NC)
#define SI static inline __attribute__((always_inline))
#define NGP (NG > 0 ? NG : 1) /* array sizes */
#define MAXD (NW + NX + NG) /* longest accumulator of the dense kernels */

/* independent blocks of the stage variables (gpmpc/ocp/qp/riccati_blocks.py finds them from the QP data): NBK groups
 * of states and inputs that no stage matrix couples, so every Riccati factor is block diagonal and riccati_blocks.c
 * runs one small recursion per block. BKX: the states of block 0, then of block 1, ... (block b from BKXO[b] to
 * BKXO[b + 1], ascending within a block); BKU, BKUO: the same for the inputs; BKXID, BKUID: the block of each state
 * and input; BKMX, BKMU: the largest block's state and input counts; BKSAME: every block has BKMX states and BKMU
 * inputs. NBK 1: no blocks. */
#ifndef NBK
#define NBK 1
#endif
#if NBK > 1
#if !defined(BKX) || !defined(BKXO) || !defined(BKU) || !defined(BKUO) || !defined(BKXID) || !defined(BKUID) || \
    !defined(BKMX) || !defined(BKMU)
#error "compile blocks with -DBKX -DBKXO -DBKU -DBKUO -DBKXID -DBKUID -DBKMX -DBKMU"
#endif
#define BKMUP (BKMU > 0 ? BKMU : 1)
static const int bk_x[NX] = {BKX}, bk_xo[NBK + 1] = {BKXO}, bk_xid[NX] = {BKXID};
static const int bk_u[NU] = {BKU}, bk_uo[NBK + 1] = {BKUO}, bk_uid[NU] = {BKUID};
#endif

/* bound arrays: the inputs of hpipm_shim.c, in its order */
enum { I_A, I_B, I_b, I_Q, I_S, I_R, I_q, I_r, I_lbx, I_ubx, I_lbu, I_ubu, I_C, I_D, I_lg, I_ug, I_Zl, I_Zu, I_zl,
       I_zu, I_lbx_mask, I_ubx_mask, I_lbu_mask, I_ubu_mask, I_lg_mask, I_ug_mask, I_x0, I_u0, N_IN };
enum { J_idxbx, J_idxbu, J_idxs, N_IDX };
enum { O_x, O_u, O_sl, O_su, O_pi, O_lam_lbx, O_lam_ubx, O_lam_lbu, O_lam_ubu, O_lam_lg, O_lam_ug, O_lam_ls,
       O_lam_us, N_OUT };
enum { GUESS_BIT = N_IN - 2, PRIMAL_ONLY_BIT = 30, INDEX_BIT = 31 }; /* INDEX_BIT: first solve, every input is new */

typedef struct {
    double t_lo[NR], t_hi[NR], l_lo[NR], l_hi[NR]; /* slacks and multipliers of the two sides of every row */
    double sl[NR], su[NR], l_sl[NR], l_su[NR];     /* soft rows: the slack variables and the multipliers of >= 0 */
    double x[(NN + 1) * NX], u[NN * NU], pi[NN * NX];
} iterate;

typedef struct {
    double *in[N_IN];
    int *idx[N_IDX];
    double *out[N_OUT];
    int iter_max, warm_start, warm_iter_max, pred_corr, stop_mu_only;
    double tol_stat, tol_eq, tol_ineq, tol_comp, mu0, t_min, tau, sigma;
    double g_scale; /* max(1, |q|, |r|, |zl|, |zu|): the stationarity tolerance is tol_stat * g_scale */
    int has_iterate; /* it holds a finished solve (warm_start 2 may start from its slacks and multipliers) */
    int transposed;  /* AT, BT, ST, CT, DT hold the bound matrices */
    /* row data of the current QP */
    double lo[NR], hi[NR], mlo[NR], mhi[NR], Zl[NR], Zu[NR], zl[NR], zu[NR];
    double sf[NR]; /* 1 on soft rows, 0 elsewhere (there sl = su = 1 and their multipliers 0, as constants) */
    iterate it, dir, aff;
    /* Newton pieces */
    double c[NR], dc[NR], rd_lo[NR], rd_hi[NR], rsl[NR], rsu[NR], D_lo[NR], D_hi[NR], eta_lo[NR], eta_hi[NR];
    double rm_lo[NR], rm_hi[NR], rm_sl[NR], rm_su[NR], e_lo[NR], e_hi[NR], W[NR], gam[NR];
    double it_lo[NR], it_hi[NR], isl[NR], isu[NR], ieta_lo[NR], ieta_hi[NR]; /* reciprocals of this iterate */
    double il_lo[NR], il_hi[NR], il_sl[NR], il_su[NR];
    double rs[(NN + 1) * NW]; /* stationarity residual per stage, w = [u; x] */
    double rb[NN * NX];       /* dynamics residual */
    double h[(NN + 1) * NW];  /* gradient of the reduced problem */
    /* Riccati factors */
    double P[(NN + 1) * NX * NX], Lr[NN * NU * NU], UT[NN * NX * NU];
    double AT[NN * NX * NX], BT[NN * NU * NX], ST[NN * NX * NU], CT[NN * NX * NGP], DT[NN * NU * NGP]; /* A' ... */
    double p[(NN + 1) * NX], v[NN * NU];
    double FA[NX * NX], FB[NX * NU];
    int ncomp;
#if NBK > 1
    /* per stage and block: the compact A, B, S', Q, R blocks and the factors P, Lr, UT (column-major, leading dimension the
     * block's size); blocked: the current stage matrices are block diagonal (else the full recursion runs) */
    double bA[NN][NBK][BKMX * BKMX], bB[NN][NBK][BKMX * BKMUP], bST[NN][NBK][BKMX * BKMUP];
    double bQ[NN + 1][NBK][BKMX * BKMX], bR[NN][NBK][BKMUP * BKMUP];
    double bP[NN + 1][NBK][BKMX * BKMX], bL[NN][NBK][BKMUP * BKMUP], bUT[NN][NBK][BKMX * BKMUP];
    int blocked;
#endif
} solver;

SI double dmax(double a, double b) { return a > b ? a : b; }
SI double dmin(double a, double b) { return a < b ? a : b; }

/* ---------------------------------------------------------------- data access (column-major, HPIPM layout) */
SI const double *Ak(const solver *s, int k) { return s->in[I_A] + k * NX * NX; }
SI const double *Bk(const solver *s, int k) { return s->in[I_B] + k * NX * NU; }
SI const double *Ck(const solver *s, int k) { return s->in[I_C] + k * NG * NX; }
SI const double *Dk(const solver *s, int k) { return s->in[I_D] + k * NG * NU; }

/* soft rows of stage k in HPIPM's slack order (x box, then path rows) and their first slack index */
SI int nsoft(int k) { return (SOFTX && k >= 1 ? NX : 0) + (SOFTG && k < NN ? NG : 0); }

/* ---------------------------------------------------------------- small dense kernels (column-major) */
/* VW doubles in one vector register (GCC/Clang vector extension): 4 with AVX, else 2 (SSE2, NEON) */
#if defined(__AVX__)
#define VW 4
#else
#define VW 2
#endif
typedef double vd __attribute__((vector_size(8 * VW)));
typedef long long vi __attribute__((vector_size(8 * VW)));
#pragma GCC diagnostic ignored "-Wpsabi" /* the vector helpers are always inlined: no vector crosses a call */
SI vd loadv(const double *p) { vd v; memcpy(&v, p, sizeof v); return v; }
SI void storev(double *p, vd v) { memcpy(p, &v, sizeof v); }

/* C (m x n) = [C] + sign * A (m x kk) op(B), B's entry (l, j) at B[l * bl + j * bj]; all column-major, m, n, kk
 * compile-time constants after inlining, so a column's accumulators live in registers */
SI void gemm_core(int m, int n, int kk, const double *restrict A, const double *restrict B, int bl, int bj,
                  double *restrict C, int add, double sign) {
    enum { MV = MAXD / VW + 1 };
    const int nv = m / VW, nr = m % VW;
    for (int j = 0; j < n; j++) {
        vd acc[MV];
        double rem[VW];
        for (int t = 0; t < nv; t++) acc[t] = add ? loadv(C + VW * t + j * m) : (vd){0.0};
        for (int i = 0; i < nr; i++) rem[i] = add ? C[VW * nv + i + j * m] : 0.0;
        for (int l = 0; l < kk; l++) {
            double b = sign * B[l * bl + j * bj];
            for (int t = 0; t < nv; t++) acc[t] += loadv(A + VW * t + l * m) * b;
            for (int i = 0; i < nr; i++) rem[i] += A[VW * nv + i + l * m] * b;
        }
        for (int t = 0; t < nv; t++) storev(C + VW * t + j * m, acc[t]);
        for (int i = 0; i < nr; i++) C[VW * nv + i + j * m] = rem[i];
    }
}

/* C (m x n) = [C +] A (m x kk) B (kk x n) */
SI void gemm(int m, int n, int kk, const double *restrict A, const double *restrict B, double *restrict C, int add) {
    gemm_core(m, n, kk, A, B, 1, kk, C, add, 1.0);
}

/* C (m x m) -= A A' for A (m x kk) */
SI void syrk_sub(int m, int kk, const double *restrict A, double *restrict C) {
    gemm_core(m, m, kk, A, A, m, 1, C, 1, -1.0);
}

/* y (m) = [y +] A (m x n) x */
SI void gemv(int m, int n, const double *restrict A, const double *restrict x, double *restrict y, int add) {
    gemm_core(m, 1, n, A, x, 1, n, y, add, 1.0);
}

/* T (n x m) = A' for A (m x n) */
SI void transpose(int m, int n, const double *restrict A, double *restrict T) {
    for (int j = 0; j < n; j++)
        for (int i = 0; i < m; i++) T[j + i * n] = A[i + j * m];
}


/* riccati_io.c */
void ric_load_rows(solver *s);
void ric_write_solution(solver *s, double *obj);

/* riccati_lq.c */
void ric_transposes(solver *s);
int ric_factorise(solver *s);
void ric_solve_lq(solver *s, iterate *d);

/* riccati_blocks.c (NBK > 1) */
void ric_load_blocks(solver *s);
int ric_factorise_blocks(solver *s);
void ric_solve_blocks(solver *s, iterate *d);
void ric_stage_products_blocks(const solver *s, int k, const double *x, const double *u, const double *pk,
                               double *gx, double *gu, double *rb);
SI int chol(int n, double *M) { /* L L' = M (n x n, column-major lower part); 0 when M is not positive definite */
    for (int j = 0; j < n; j++) {
        double d = M[j + j * n];
        for (int k = 0; k < j; k++) d -= M[j + k * n] * M[j + k * n];
        if (!(d > 0.0)) return 0;
        d = sqrt(d);
        M[j + j * n] = d;
        double inv = 1.0 / d;
        for (int i = j + 1; i < n; i++) {
            double a = M[i + j * n];
            for (int k = 0; k < j; k++) a -= M[i + k * n] * M[j + k * n];
            M[i + j * n] = a * inv;
        }
    }
    return 1;
}

#endif
