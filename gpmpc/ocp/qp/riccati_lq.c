/* The Riccati recursion of the riccati QP solver's Newton systems (the reduced stage problem of riccati_ipm.c):
 * the transposed stage matrices, the backward factorisation and the solve of one right-hand side. */
#include "riccati_ipm.h"

/* the transposed stage matrices A', B', S', C', D' (once per solve) */
void ric_transposes(solver *s) {
    for (int k = 0; k < NN; k++) {
        transpose(NX, NX, Ak(s, k), s->AT + k * NX * NX);
        transpose(NX, NU, Bk(s, k), s->BT + k * NU * NX);
        transpose(NU, NX, s->in[I_S] + k * NU * NX, s->ST + k * NX * NU);
        if (NG) {
            transpose(NG, NX, Ck(s, k), s->CT + k * NX * NG);
            transpose(NG, NU, Dk(s, k), s->DT + k * NU * NG);
        }
    }
}

/* the reduced Hessian blocks of stage k (eliminated rows included): R + diag W_u + D' W D (NU x NU),
 * S' + C' W D (NX x NU) and Q + diag W_x + C' W C (NX x NX) */
static void stage_blocks(const solver *s, int k, double *restrict Rt, double *restrict ST, double *restrict Qt) {
    const double *Q = s->in[I_Q] + k * NX * NX, *W = s->W + k * NC;
    for (int i = 0; i < NX * NX; i++) Qt[i] = Q[i];
    for (int i = 0; i < NX; i++) Qt[i + i * NX] += W[NU + i];
    if (k == NN) return;
    const double *R = s->in[I_R] + k * NU * NU;
    for (int i = 0; i < NU * NU; i++) Rt[i] = R[i];
    for (int i = 0; i < NU; i++) Rt[i + i * NU] += W[i];
    memcpy(ST, s->ST + k * NX * NU, sizeof(double) * NX * NU);
    if (NG) { /* [D C]' W [D C] with CTw = C' diag(w), DTw = D' diag(w) */
        const double *C = Ck(s, k), *D = Dk(s, k), *CT = s->CT + k * NX * NG, *DT = s->DT + k * NU * NG;
        double CTw[NX * NGP], DTw[NU * NGP];
        for (int g = 0; g < NG; g++) {
            double w = W[NU + NX + g];
            for (int i = 0; i < NX; i++) CTw[i + g * NX] = CT[i + g * NX] * w;
            for (int i = 0; i < NU; i++) DTw[i + g * NU] = DT[i + g * NU] * w;
        }
        gemm(NU, NU, NG, DTw, D, Rt, 1);
        gemm(NX, NU, NG, CTw, D, ST, 1);
        gemm(NX, NX, NG, CTw, C, Qt, 1);
    }
}

/* backward Riccati factorisation: P_N, and per stage k < N: Lr (chol Rbar), UT = (Lr^-1 Sbar)', P_k = Qbar - U'U,
 * with Rbar = R~ + B' F B, Sbar' = S~' + A' F B, Qbar = Q~ + A' F A, F = P_{k+1}; A', B' kept for the solves.
 * Returns 0 when an Rbar is not positive definite. */
int ric_factorise(solver *s) {
#if NBK > 1
    if (s->blocked) return ric_factorise_blocks(s);
#endif
    double Rt[NU * NU], ST[NX * NU];
    stage_blocks(s, NN, Rt, ST, s->P + NN * NX * NX);
    for (int k = NN - 1; k >= 0; k--) {
        const double *A = Ak(s, k), *B = Bk(s, k), *F = s->P + (k + 1) * NX * NX;
        const double *AT = s->AT + k * NX * NX, *BT = s->BT + k * NU * NX;
        double *FA = s->FA, *FB = s->FB;
        double *Lr = s->Lr + k * NU * NU, *UT = s->UT + k * NX * NU, *Pk = s->P + k * NX * NX;
        double Qt[NX * NX];
        stage_blocks(s, k, Lr, ST, Qt);
        gemm(NX, NU, NX, F, B, FB, 0);
        gemm(NU, NU, NX, BT, FB, Lr, 1); /* Rbar */
        gemm(NX, NU, NX, AT, FB, ST, 1); /* Sbar' */
        if (!chol(NU, Lr)) return 0;
        for (int i = 0; i < NU; i++) { /* UT[:, i] = (Sbar'[:, i] - sum_{l<i} Lr[i, l] UT[:, l]) / Lr[i, i] */
            double acc[NX], inv = 1.0 / Lr[i + i * NU];
            for (int r = 0; r < NX; r++) acc[r] = ST[r + i * NX];
            for (int l = 0; l < i; l++) {
                double c = Lr[i + l * NU];
                for (int r = 0; r < NX; r++) acc[r] -= c * UT[r + l * NX];
            }
            for (int r = 0; r < NX; r++) UT[r + i * NX] = acc[r] * inv;
        }
        if (k == 0) break; /* x_0 is fixed: no P_0 */
        gemm(NX, NX, NX, F, A, FA, 0);
        for (int i = 0; i < NX * NX; i++) Pk[i] = Qt[i];
        gemm(NX, NX, NX, AT, FA, Pk, 1);
        syrk_sub(NX, NU, UT, Pk);
        for (int j = 0; j < NX; j++) /* the lower triangle mirrored: P_k exactly symmetric (no rounding pile-up) */
            for (int i = j + 1; i < NX; i++) Pk[j + i * NX] = Pk[i + j * NX];
    }
    return 1;
}

/* the Riccati solve of the reduced problem (gradient s->h, dynamics residual s->rb) into d (dx, du, dpi) */
void ric_solve_lq(solver *s, iterate *d) {
#if NBK > 1
    if (s->blocked) {
        ric_solve_blocks(s, d);
        return;
    }
#endif
    double *p = s->p, *v = s->v;
    for (int i = 0; i < NX; i++) p[NN * NX + i] = s->h[NN * NW + NU + i];
    for (int k = NN - 1; k >= 0; k--) {
        const double *AT = s->AT + k * NX * NX, *BT = s->BT + k * NU * NX, *F = s->P + (k + 1) * NX * NX;
        const double *p1 = p + (k + 1) * NX, *rb = s->rb + k * NX, *h = s->h + k * NW;
        const double *Lr = s->Lr + k * NU * NU, *UT = s->UT + k * NX * NU;
        double f[NX], rbar[NU];
        for (int i = 0; i < NX; i++) f[i] = p1[i];
        gemv(NX, NX, F, rb, f, 1);
        for (int i = 0; i < NU; i++) rbar[i] = h[i];
        gemv(NU, NX, BT, f, rbar, 1);
        double *vk = v + k * NU; /* v = Lr^-1 rbar */
        for (int i = 0; i < NU; i++) {
            double a = rbar[i];
            for (int l = 0; l < i; l++) a -= Lr[i + l * NU] * vk[l];
            vk[i] = a / Lr[i + i * NU];
        }
        if (k == 0) break;
        double *pk = p + k * NX, nv[NU]; /* p_k = q + A' f - U' v */
        for (int i = 0; i < NX; i++) pk[i] = h[NU + i];
        gemv(NX, NX, AT, f, pk, 1);
        for (int i = 0; i < NU; i++) nv[i] = -vk[i];
        gemv(NX, NU, UT, nv, pk, 1);
    }
    for (int i = 0; i < NX; i++) d->x[i] = 0.0;
    for (int k = 0; k < NN; k++) {
        const double *A = Ak(s, k), *B = Bk(s, k), *F = s->P + (k + 1) * NX * NX, *p1 = p + (k + 1) * NX;
        const double *Lr = s->Lr + k * NU * NU, *UT = s->UT + k * NX * NU, *vk = v + k * NU, *rb = s->rb + k * NX;
        const double *dx = d->x + k * NX;
        double *du = d->u + k * NU, *dx1 = d->x + (k + 1) * NX, *dp = d->pi + k * NX, w[NU];
        for (int i = 0; i < NU; i++) { /* du = -Lr^-T (U dx + v) */
            double a = vk[i];
            for (int l = 0; l < NX; l++) a += UT[l + i * NX] * dx[l];
            w[i] = a;
        }
        for (int i = NU - 1; i >= 0; i--) { /* w <- Lr^-T w */
            double a = w[i];
            for (int l = i + 1; l < NU; l++) a -= Lr[l + i * NU] * w[l];
            w[i] = a / Lr[i + i * NU];
        }
        for (int i = 0; i < NU; i++) du[i] = -w[i];
        for (int i = 0; i < NX; i++) dx1[i] = rb[i];
        gemv(NX, NX, A, dx, dx1, 1);
        gemv(NX, NU, B, du, dx1, 1);
        for (int i = 0; i < NX; i++) dp[i] = p1[i];
        gemv(NX, NX, F, dx1, dp, 1);
    }
}
