/* The Riccati recursion of riccati_lq.c block by block, for QPs whose stage matrices A, B, Q, S, R are block diagonal
 * in the state/input groups of riccati_ipm.h (NBK > 1; e.g. a feedback-linearised arm: one double integrator per
 * joint). With block-diagonal stage matrices every P_k, Rbar, Sbar, Lr and U is block diagonal too, so the recursion
 * splits into one small recursion per block: the same sums as the full one without its products with the exact zeros
 * between blocks (NBK blocks of n states cost NBK n^3 instead of (NBK n)^3 per stage). ric_load_blocks checks the
 * structure whenever the stage matrices change (s->blocked); a QP that couples two blocks takes the full recursion. */
#include "riccati_ipm.h"

#if NBK > 1
/* the state and input counts of block b: compile-time constants when every block has the same (BKSAME), so the
 * compiler unrolls the block loops */
#ifdef BKSAME
#define BLOCK_SIZES(b) const int n = BKMX, m = BKMU
#else
#define BLOCK_SIZES(b) const int n = bk_xo[(b) + 1] - bk_xo[(b)], m = bk_uo[(b) + 1] - bk_uo[(b)]
#endif

/* the compact A, B, S' blocks of every stage, and s->blocked: no entry of A, B, Q, S, R couples two blocks */
void ric_load_blocks(solver *s) {
    int ok = 1;
    for (int k = 0; k <= NN && ok; k++) {
        const double *Q = s->in[I_Q] + k * NX * NX;
        for (int j = 0; j < NX; j++)
            for (int i = 0; i < NX; i++) ok &= bk_xid[i] == bk_xid[j] || Q[i + j * NX] == 0.0;
        if (k == NN) break;
        const double *A = Ak(s, k), *B = Bk(s, k), *S = s->in[I_S] + k * NU * NX, *R = s->in[I_R] + k * NU * NU;
        for (int j = 0; j < NX; j++)
            for (int i = 0; i < NX; i++) ok &= bk_xid[i] == bk_xid[j] || A[i + j * NX] == 0.0;
        for (int j = 0; j < NU; j++)
            for (int i = 0; i < NX; i++) ok &= bk_xid[i] == bk_uid[j] || (B[i + j * NX] == 0.0 && S[j + i * NU] == 0.0);
        for (int j = 0; j < NU; j++)
            for (int i = 0; i < NU; i++) ok &= bk_uid[i] == bk_uid[j] || R[i + j * NU] == 0.0;
    }
    s->blocked = ok;
    if (!ok) return;
    for (int k = 0; k <= NN; k++) {
        const double *Q = s->in[I_Q] + k * NX * NX;
        for (int b = 0; b < NBK; b++) {
            BLOCK_SIZES(b);
            const int *ix = bk_x + bk_xo[b], *iu = bk_u + bk_uo[b];
            for (int j = 0; j < n; j++)
                for (int i = 0; i < n; i++) s->bQ[k][b][i + j * n] = Q[ix[i] + ix[j] * NX];
            if (k == NN) continue;
            const double *A = Ak(s, k), *B = Bk(s, k), *ST = s->ST + k * NX * NU, *R = s->in[I_R] + k * NU * NU;
            for (int j = 0; j < n; j++)
                for (int i = 0; i < n; i++) s->bA[k][b][i + j * n] = A[ix[i] + ix[j] * NX];
            for (int j = 0; j < m; j++)
                for (int i = 0; i < n; i++) {
                    s->bB[k][b][i + j * n] = B[ix[i] + iu[j] * NX];
                    s->bST[k][b][i + j * n] = ST[ix[i] + iu[j] * NX];
                }
            for (int j = 0; j < m; j++)
                for (int i = 0; i < m; i++) s->bR[k][b][i + j * m] = R[iu[i] + iu[j] * NU];
        }
    }
}

/* the stage products of the residuals of riccati_ipm.c block by block, added in the full code's order:
 * gx += Q x (+ S' u + A' pi), gu += R u + S x + B' pi, rb += A x + B u (k < N) */
void ric_stage_products_blocks(const solver *s, int k, const double *x, const double *u, const double *pk,
                               double *gx, double *gu, double *rb) {
    for (int b = 0; b < NBK; b++) {
        BLOCK_SIZES(b);
        const int *ix = bk_x + bk_xo[b], *iu = bk_u + bk_uo[b];
        const double *Q = s->bQ[k][b];
        double ax[BKMX];
        for (int i = 0; i < n; i++) {
            double a = gx[ix[i]];
            for (int l = 0; l < n; l++) a += Q[i + l * n] * x[ix[l]];
            ax[i] = a;
        }
        if (k < NN) {
            const double *A = s->bA[k][b], *B = s->bB[k][b], *ST = s->bST[k][b], *R = s->bR[k][b];
            for (int i = 0; i < m; i++) {
                double a = gu[iu[i]];
                for (int l = 0; l < m; l++) a += R[i + l * m] * u[iu[l]];
                for (int l = 0; l < n; l++) a += ST[l + i * n] * x[ix[l]];
                for (int l = 0; l < n; l++) a += B[l + i * n] * pk[ix[l]];
                gu[iu[i]] = a;
            }
            for (int i = 0; i < n; i++) {
                double a = ax[i], c = rb[ix[i]];
                for (int l = 0; l < m; l++) a += ST[i + l * n] * u[iu[l]];
                for (int l = 0; l < n; l++) a += A[l + i * n] * pk[ix[l]];
                for (int l = 0; l < n; l++) c += A[i + l * n] * x[ix[l]];
                for (int l = 0; l < m; l++) c += B[i + l * n] * u[iu[l]];
                ax[i] = a;
                rb[ix[i]] = c;
            }
        }
        for (int i = 0; i < n; i++) gx[ix[i]] = ax[i];
    }
}

/* Qt = Q[ix, ix] + diag W_x of stage k, block b (n x n) */
SI void q_block(const solver *s, int k, int b, int n, const int *ix, double *restrict Qt) {
    const double *W = s->W + k * NC;
    memcpy(Qt, s->bQ[k][b], sizeof(double) * n * n);
    for (int i = 0; i < n; i++) Qt[i + i * n] += W[NU + ix[i]];
}

/* ric_factorise of riccati_lq.c on every block (its comments hold the equations); 0 when an Rbar block is not
 * positive definite */
int ric_factorise_blocks(solver *s) {
    for (int b = 0; b < NBK; b++) {
        BLOCK_SIZES(b);
        const int *ix = bk_x + bk_xo[b], *iu = bk_u + bk_uo[b];
        q_block(s, NN, b, n, ix, s->bP[NN][b]);
        for (int k = NN - 1; k >= 0; k--) {
            const double *F = s->bP[k + 1][b], *A = s->bA[k][b], *B = s->bB[k][b];
            const double *W = s->W + k * NC;
            double *Lr = s->bL[k][b], *UT = s->bUT[k][b], *Pk = s->bP[k][b];
            double ST[BKMX * BKMUP], FB[BKMX * BKMUP];
            memcpy(Lr, s->bR[k][b], sizeof(double) * m * m);
            for (int i = 0; i < m; i++) Lr[i + i * m] += W[iu[i]];
            memcpy(ST, s->bST[k][b], sizeof(double) * n * m);
            for (int c = 0; c < m; c++) /* FB = F B */
                for (int r = 0; r < n; r++) {
                    double a = 0.0;
                    for (int l = 0; l < n; l++) a += F[r + l * n] * B[l + c * n];
                    FB[r + c * n] = a;
                }
            for (int j = 0; j < m; j++) /* Rbar = Rt + B' FB */
                for (int i = 0; i < m; i++) {
                    double a = Lr[i + j * m];
                    for (int l = 0; l < n; l++) a += B[l + i * n] * FB[l + j * n];
                    Lr[i + j * m] = a;
                }
            for (int c = 0; c < m; c++) /* Sbar' = S~' + A' FB */
                for (int r = 0; r < n; r++) {
                    double a = ST[r + c * n];
                    for (int l = 0; l < n; l++) a += A[l + r * n] * FB[l + c * n];
                    ST[r + c * n] = a;
                }
            if (!chol(m, Lr)) return 0;
            for (int i = 0; i < m; i++) { /* UT = (Lr^-1 Sbar)' */
                double inv = 1.0 / Lr[i + i * m];
                for (int r = 0; r < n; r++) {
                    double a = ST[r + i * n];
                    for (int l = 0; l < i; l++) a -= Lr[i + l * m] * UT[r + l * n];
                    UT[r + i * n] = a * inv;
                }
            }
            if (k == 0) break; /* x_0 is fixed: no P_0 */
            double FA[BKMX * BKMX];
            for (int c = 0; c < n; c++) /* FA = F A */
                for (int r = 0; r < n; r++) {
                    double a = 0.0;
                    for (int l = 0; l < n; l++) a += F[r + l * n] * A[l + c * n];
                    FA[r + c * n] = a;
                }
            q_block(s, k, b, n, ix, Pk);
            for (int c = 0; c < n; c++) /* P_k = Qt + A' FA - U' U, lower triangle mirrored */
                for (int r = c; r < n; r++) {
                    double a = Pk[r + c * n];
                    for (int l = 0; l < n; l++) a += A[l + r * n] * FA[l + c * n];
                    for (int l = 0; l < m; l++) a += UT[r + l * n] * -UT[c + l * n];
                    Pk[r + c * n] = Pk[c + r * n] = a;
                }
        }
    }
    return 1;
}

/* ric_solve_lq of riccati_lq.c on every block: the reduced problem (gradient s->h, dynamics residual s->rb) into d */
void ric_solve_blocks(solver *s, iterate *d) {
    double *p = s->p, *v = s->v;
    for (int i = 0; i < NX; i++) p[NN * NX + i] = s->h[NN * NW + NU + i];
    for (int i = 0; i < NX; i++) d->x[i] = 0.0;
    for (int b = 0; b < NBK; b++) {
        BLOCK_SIZES(b);
        const int *ix = bk_x + bk_xo[b], *iu = bk_u + bk_uo[b];
        for (int k = NN - 1; k >= 0; k--) {
            const double *F = s->bP[k + 1][b], *A = s->bA[k][b], *B = s->bB[k][b];
            const double *Lr = s->bL[k][b], *UT = s->bUT[k][b];
            const double *p1 = p + (k + 1) * NX, *rb = s->rb + k * NX, *h = s->h + k * NW;
            double f[BKMX], *vk = v + k * NU;
            for (int i = 0; i < n; i++) { /* f = p_{k+1} + F rb */
                double a = p1[ix[i]];
                for (int l = 0; l < n; l++) a += F[i + l * n] * rb[ix[l]];
                f[i] = a;
            }
            for (int i = 0; i < m; i++) { /* v = Lr^-1 (h_u + B' f) */
                double a = h[iu[i]];
                for (int l = 0; l < n; l++) a += B[l + i * n] * f[l];
                for (int l = 0; l < i; l++) a -= Lr[i + l * m] * vk[iu[l]];
                vk[iu[i]] = a / Lr[i + i * m];
            }
            if (k == 0) break;
            double *pk = p + k * NX;
            for (int i = 0; i < n; i++) { /* p_k = h_x + A' f - U' v */
                double a = h[NU + ix[i]];
                for (int l = 0; l < n; l++) a += A[l + i * n] * f[l];
                for (int l = 0; l < m; l++) a += UT[i + l * n] * -vk[iu[l]];
                pk[ix[i]] = a;
            }
        }
        for (int k = 0; k < NN; k++) {
            const double *F = s->bP[k + 1][b], *A = s->bA[k][b], *B = s->bB[k][b];
            const double *Lr = s->bL[k][b], *UT = s->bUT[k][b], *vk = v + k * NU;
            const double *p1 = p + (k + 1) * NX, *rb = s->rb + k * NX, *dx = d->x + k * NX;
            double *du = d->u + k * NU, *dx1 = d->x + (k + 1) * NX, *dp = d->pi + k * NX, w[BKMUP];
            for (int i = 0; i < m; i++) { /* du = -Lr^-T (U dx + v) */
                double a = vk[iu[i]];
                for (int l = 0; l < n; l++) a += UT[l + i * n] * dx[ix[l]];
                w[i] = a;
            }
            for (int i = m - 1; i >= 0; i--) {
                double a = w[i];
                for (int l = i + 1; l < m; l++) a -= Lr[l + i * m] * w[l];
                w[i] = a / Lr[i + i * m];
            }
            for (int i = 0; i < m; i++) du[iu[i]] = -w[i];
            double y[BKMX];
            for (int i = 0; i < n; i++) { /* dx_{k+1} = rb + A dx + B du */
                double a = rb[ix[i]];
                for (int l = 0; l < n; l++) a += A[i + l * n] * dx[ix[l]];
                for (int l = 0; l < m; l++) a += B[i + l * n] * du[iu[l]];
                y[i] = a;
            }
            for (int i = 0; i < n; i++) dx1[ix[i]] = y[i];
            for (int i = 0; i < n; i++) { /* dpi_k = p_{k+1} + F dx_{k+1} */
                double a = p1[ix[i]];
                for (int l = 0; l < n; l++) a += F[i + l * n] * y[l];
                dp[ix[i]] = a;
            }
        }
    }
}
#else
typedef int ric_no_blocks; /* NBK 1: the full recursion of riccati_lq.c only */
#endif
