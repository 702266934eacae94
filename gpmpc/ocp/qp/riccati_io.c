/* Data in and out of the riccati QP solver: the row data of the QP from the bound arrays (HPIPM's field layout) and
 * the solution written back in HPIPM's solution fields. */
#include "riccati_ipm.h"

/* ---------------------------------------------------------------- row data of the QP */
void ric_load_rows(solver *s) {
    int soff = 0;
    for (int k = 0; k <= NN; k++) {
        double *lo = s->lo + k * NC, *hi = s->hi + k * NC, *ml = s->mlo + k * NC, *mh = s->mhi + k * NC;
        for (int i = 0; i < NC; i++) {
            int r = k * NC + i;
            lo[i] = hi[i] = ml[i] = mh[i] = 0.0;
            s->sf[r] = s->Zl[r] = s->Zu[r] = s->zl[r] = s->zu[r] = 0.0;
        }
        if (k < NN)
            for (int i = 0; i < NU; i++) {
                lo[i] = s->in[I_lbu][k * NU + i]; hi[i] = s->in[I_ubu][k * NU + i];
                ml[i] = s->in[I_lbu_mask][k * NU + i]; mh[i] = s->in[I_ubu_mask][k * NU + i];
            }
        if (k > 0) /* stage 0: the fixed initial state, no inequality */
            for (int i = 0; i < NX; i++) {
                lo[NU + i] = s->in[I_lbx][k * NX + i]; hi[NU + i] = s->in[I_ubx][k * NX + i];
                ml[NU + i] = s->in[I_lbx_mask][k * NX + i]; mh[NU + i] = s->in[I_ubx_mask][k * NX + i];
            }
        if (k < NN)
            for (int i = 0; i < NG; i++) {
                lo[NU + NX + i] = s->in[I_lg][k * NG + i]; hi[NU + NX + i] = s->in[I_ug][k * NG + i];
                ml[NU + NX + i] = s->in[I_lg_mask][k * NG + i]; mh[NU + NX + i] = s->in[I_ug_mask][k * NG + i];
            }
        int j = soff;
        if (SOFTX && k >= 1)
            for (int i = 0; i < NX; i++, j++) {
                int r = k * NC + NU + i;
                s->sf[r] = 1.0;
                s->Zl[r] = s->in[I_Zl][j]; s->Zu[r] = s->in[I_Zu][j]; s->zl[r] = s->in[I_zl][j]; s->zu[r] = s->in[I_zu][j];
            }
        if (SOFTG && k < NN)
            for (int i = 0; i < NG; i++, j++) {
                int r = k * NC + NU + NX + i;
                s->sf[r] = 1.0;
                s->Zl[r] = s->in[I_Zl][j]; s->Zu[r] = s->in[I_Zu][j]; s->zl[r] = s->in[I_zl][j]; s->zu[r] = s->in[I_zu][j];
            }
        soff += nsoft(k);
    }
    int n = 0;
    for (int r = 0; r < NR; r++) n += (s->mlo[r] != 0.0) + (s->mhi[r] != 0.0) + 2 * (s->sf[r] != 0.0);
    s->ncomp = n;
    double g = 1.0;
    for (int i = 0; i < (NN + 1) * NX; i++) g = dmax(g, fabs(s->in[I_q][i]));
    for (int i = 0; i < NN * NU; i++) g = dmax(g, fabs(s->in[I_r][i]));
    for (int r = 0; r < NR; r++) g = dmax(g, dmax(fabs(s->zl[r]), fabs(s->zu[r])));
    s->g_scale = g;
}

/* ---------------------------------------------------------------- outputs (HPIPM's solution fields) */
void ric_write_solution(solver *s, double *obj) {
    const iterate *v = &s->it;
    memcpy(s->out[O_x], v->x, sizeof(v->x));
    memcpy(s->out[O_u], v->u, sizeof(v->u));
    memcpy(s->out[O_pi], v->pi, sizeof(v->pi));
    int j = 0;
    double o = 0.0;
    for (int k = 0; k <= NN; k++) {
        const double *Ll = v->l_lo + k * NC, *Lh = v->l_hi + k * NC, *ml = s->mlo + k * NC, *mh = s->mhi + k * NC;
        if (k < NN)
            for (int i = 0; i < NU; i++) {
                s->out[O_lam_lbu][k * NU + i] = ml[i] * Ll[i];
                s->out[O_lam_ubu][k * NU + i] = mh[i] * Lh[i];
            }
        if (k > 0)
            for (int i = 0; i < NX; i++) {
                s->out[O_lam_lbx][k * NX + i] = ml[NU + i] * Ll[NU + i];
                s->out[O_lam_ubx][k * NX + i] = mh[NU + i] * Lh[NU + i];
            }
        if (k < NN)
            for (int i = 0; i < NG; i++) {
                s->out[O_lam_lg][k * NG + i] = ml[NU + NX + i] * Ll[NU + NX + i];
                s->out[O_lam_ug][k * NG + i] = mh[NU + NX + i] * Lh[NU + NX + i];
            }
        for (int i = 0; i < NC; i++) {
            int r = k * NC + i;
            if (!s->sf[r]) continue;
            s->out[O_sl][j] = v->sl[r]; s->out[O_su][j] = v->su[r];
            s->out[O_lam_ls][j] = v->l_sl[r]; s->out[O_lam_us][j] = v->l_su[r];
            o += 0.5 * s->Zl[r] * v->sl[r] * v->sl[r] + s->zl[r] * v->sl[r];
            o += 0.5 * s->Zu[r] * v->su[r] * v->su[r] + s->zu[r] * v->su[r];
            j++;
        }
    }
    /* objective, and the multiplier of x_0 = x0 from the stationarity of x_0 (its residual with no bound term) */
    for (int k = 0; k <= NN; k++) {
        const double *x = v->x + k * NX, *Q = s->in[I_Q] + k * NX * NX, *q = s->in[I_q] + k * NX;
        for (int i = 0; i < NX; i++) {
            double a = 0.0;
            for (int l = 0; l < NX; l++) a += Q[i + l * NX] * x[l];
            o += x[i] * (0.5 * a + q[i]);
        }
        if (k < NN) {
            const double *u = v->u + k * NU, *S = s->in[I_S] + k * NU * NX, *R = s->in[I_R] + k * NU * NU;
            const double *r = s->in[I_r] + k * NU;
            for (int i = 0; i < NU; i++) {
                double a = 0.0, b = 0.0;
                for (int l = 0; l < NU; l++) a += R[i + l * NU] * u[l];
                for (int l = 0; l < NX; l++) b += S[i + l * NU] * x[l];
                o += u[i] * (0.5 * a + b + r[i]);
            }
        }
    }
    *obj = o;
    const double *g0 = s->rs + NU; /* x part of stage 0's stationarity residual = -(lam_ubx0 - lam_lbx0) */
    for (int i = 0; i < NX; i++) {
        s->out[O_lam_ubx][i] = dmax(-g0[i], 0.0);
        s->out[O_lam_lbx][i] = dmax(g0[i], 0.0);
    }
}

