/* Dimension-specialised primal-dual interior-point solver for the OCP QP of gpmpc.ocp.qp.riccati, with a Riccati
 * recursion as its linear-algebra core (Mehrotra predictor-corrector, one factorisation and two solves per
 * iteration). Compiled once per OCP shape with -DNN (horizon), -DNX, -DNU, -DNG (path rows), -DSOFTX, -DSOFTG (soft x
 * box of stages 1..N, soft path rows of stages 0..N-1), so every loop has a constant trip count.
 *
 * The QP (stage k = 0..N, no u_N; HPIPM's conventions and field layout, see hpipm_shim.c):
 *   min sum_k 0.5 [u; x]' [R S; S' Q] [u; x] + r' u + q' x + sum_soft 0.5 Zl sl^2 + zl sl + 0.5 Zu su^2 + zu su
 *   s.t. x_{k+1} = A_k x_k + B_k u_k + b_k,  lbu <= u <= ubu,  lbx <= x <= ubx,  lg <= C x + D u <= ug,
 *        soft rows: c + sl >= lo, c - su <= hi, sl, su >= 0;  x_0 = lbx_0 = ubx_0 (the initial state is fixed).
 * Every inequality side g(v) >= 0 has a slack t = g(v) and a multiplier lam; a side whose mask is 0 is absent.
 * Newton step (Lagrangian f + pi_k'(A x + B u + b - x_{k+1}) - sum lam g): with D = lam / t and
 * rho = (r_m + lam r_d) / t the soft slacks are eliminated row by row, which leaves per row the weight
 * W = Deff_lo + Deff_hi on a a' and the gradient gamma a; the reduced stage problem
 *   min sum 0.5 dw' (H + sum W a a') dw + (r_stat + sum gamma a)' dw  s.t.  dx_{k+1} = A dx + B du + r_dyn, dx_0 = 0
 * is solved by the classical Riccati recursion P_k = Qbar - Sbar' Rbar^-1 Sbar. */
#include "riccati_ipm.h"

/* constraint values c = [u; x; C x + D u] of every row at iterate v (dc = the same of a direction) */
static void rows_of(const solver *s, const iterate *v, double *c) {
    for (int k = 0; k <= NN; k++) {
        double *ck = c + k * NC;
        const double *x = v->x + k * NX;
        for (int i = 0; i < NU; i++) ck[i] = k < NN ? v->u[k * NU + i] : 0.0;
        for (int i = 0; i < NX; i++) ck[NU + i] = x[i];
        if (NG && k < NN) {
            gemv(NG, NX, Ck(s, k), x, ck + NU + NX, 0);
            gemv(NG, NU, Dk(s, k), v->u + k * NU, ck + NU + NX, 1);
        } else {
            for (int i = 0; i < NG; i++) ck[NU + NX + i] = 0.0;
        }
    }
}

/* ---------------------------------------------------------------- residuals; returns mu */
static double residuals(solver *s, double *res) {
    iterate *v = &s->it;
    rows_of(s, v, s->c);
    double rstat = 0.0, rineq = 0.0, req = 0.0, comp = 0.0;
    for (int r = 0; r < NR; r++) {
        double sf = s->sf[r], sl = v->sl[r], su = v->su[r];
        s->rd_lo[r] = s->mlo[r] * (s->c[r] - s->lo[r] + sf * sl - v->t_lo[r]);
        s->rd_hi[r] = s->mhi[r] * (s->hi[r] - s->c[r] + sf * su - v->t_hi[r]);
        rineq = dmax(rineq, dmax(fabs(s->rd_lo[r]), fabs(s->rd_hi[r])));
        comp += v->t_lo[r] * v->l_lo[r] + v->t_hi[r] * v->l_hi[r] + sl * v->l_sl[r] + su * v->l_su[r];
        s->rsl[r] = sf * (s->Zl[r] * sl + s->zl[r] - v->l_lo[r] - v->l_sl[r]);
        s->rsu[r] = sf * (s->Zu[r] * su + s->zu[r] - v->l_hi[r] - v->l_su[r]);
        rstat = dmax(rstat, dmax(fabs(s->rsl[r]), fabs(s->rsu[r])));
    }
    for (int k = 0; k <= NN; k++) {
        double *g = s->rs + k * NW, *gu = g, *gx = g + NU; /* [u; x] */
        const double *x = v->x + k * NX, *u = v->u + k * NU;
        const double *q = s->in[I_q] + k * NX, *r = s->in[I_r] + k * NU, *pk = v->pi + k * NX;
        double *rb = s->rb + k * NX; /* A x + B u + b - x_{k+1} */
        for (int i = 0; i < NX; i++) gx[i] = q[i];
        for (int i = 0; i < NU; i++) gu[i] = k < NN ? r[i] : 0.0;
        if (k < NN) {
            const double *b = s->in[I_b] + k * NX, *x1 = v->x + (k + 1) * NX;
            for (int i = 0; i < NX; i++) rb[i] = b[i] - x1[i];
        }
#if NBK > 1
        if (s->blocked)
            ric_stage_products_blocks(s, k, x, u, pk, gx, gu, rb);
        else
#endif
        {
            gemv(NX, NX, s->in[I_Q] + k * NX * NX, x, gx, 1);
            if (k < NN) {
                gemv(NU, NU, s->in[I_R] + k * NU * NU, u, gu, 1);
                gemv(NU, NX, s->in[I_S] + k * NU * NX, x, gu, 1);
                gemv(NU, NX, s->BT + k * NU * NX, pk, gu, 1);
                gemv(NX, NU, s->ST + k * NX * NU, u, gx, 1);
                gemv(NX, NX, s->AT + k * NX * NX, pk, gx, 1);
                gemv(NX, NX, Ak(s, k), x, rb, 1);
                gemv(NX, NU, Bk(s, k), u, rb, 1);
            }
        }
        if (k < NN)
            for (int i = 0; i < NX; i++) req = dmax(req, fabs(rb[i]));
        if (k > 0)
            for (int i = 0; i < NX; i++) gx[i] -= v->pi[(k - 1) * NX + i];
        /* inequality terms: + a (lam_hi - lam_lo) */
        const double *Ll = v->l_lo + k * NC, *Lh = v->l_hi + k * NC;
        for (int i = 0; i < NU + NX; i++) g[i] += Lh[i] - Ll[i];
        if (NG && k < NN) {
            double dg[NGP];
            for (int i = 0; i < NG; i++) dg[i] = Lh[NU + NX + i] - Ll[NU + NX + i];
            gemv(NU, NG, s->DT + k * NU * NG, dg, gu, 1);
            gemv(NX, NG, s->CT + k * NX * NG, dg, gx, 1);
        }
        int i0 = k < NN ? 0 : NU, i1 = k > 0 ? NW : NU; /* stage 0: x_0 is no variable; stage N: no u */
        for (int i = i0; i < i1; i++) rstat = dmax(rstat, fabs(g[i]));
    }
    double mu = s->ncomp ? comp / s->ncomp : 0.0;
    res[0] = rstat; res[1] = req; res[2] = rineq; res[3] = mu;
    return mu;
}

/* ---------------------------------------------------------------- Newton system */
/* reciprocals of the iterate, D = lam / t and the eliminated row weights W (eq. of the header); branch-free: a masked
 * side has t = 1, lam = 0 and a hard row sl = su = 1, lam_sl = lam_su = 0, so their terms vanish */
static void weights(solver *s) {
    const iterate *v = &s->it;
    #pragma GCC ivdep /* the row arrays are distinct members */
    for (int r = 0; r < NR; r++) {
        double itl = 1.0 / v->t_lo[r], ith = 1.0 / v->t_hi[r], isl = 1.0 / v->sl[r], isu = 1.0 / v->su[r];
        s->it_lo[r] = itl; s->it_hi[r] = ith; s->isl[r] = isl; s->isu[r] = isu;
        s->il_lo[r] = 1.0 / (v->l_lo[r] + (1.0 - s->mlo[r])); s->il_hi[r] = 1.0 / (v->l_hi[r] + (1.0 - s->mhi[r]));
        s->il_sl[r] = 1.0 / (v->l_sl[r] + (1.0 - s->sf[r])); s->il_su[r] = 1.0 / (v->l_su[r] + (1.0 - s->sf[r]));
        double Dl = v->l_lo[r] * itl, Dh = v->l_hi[r] * ith, sf = s->sf[r];
        double iel = 1.0 / (s->Zl[r] + Dl + v->l_sl[r] * isl + (1.0 - sf));
        double ieh = 1.0 / (s->Zu[r] + Dh + v->l_su[r] * isu + (1.0 - sf));
        s->D_lo[r] = Dl; s->D_hi[r] = Dh; s->ieta_lo[r] = iel; s->ieta_hi[r] = ieh;
        s->W[r] = Dl - sf * Dl * Dl * iel + Dh - sf * Dh * Dh * ieh; /* soft: D (Z + D_s) / eta */
    }
}

/* right-hand side of the reduced problem for complementarity residuals rm (rm_lo, rm_hi, rm_sl, rm_su):
 * rho = (rm + lam rd) / t, soft rows eliminated; h = rs + sum gamma a */
static void reduced_gradient(solver *s) {
    const iterate *v = &s->it;
    #pragma GCC ivdep /* the row arrays are distinct members */
    for (int r = 0; r < NR; r++) {
        double rl = (s->rm_lo[r] + v->l_lo[r] * s->rd_lo[r]) * s->it_lo[r];
        double rh = (s->rm_hi[r] + v->l_hi[r] * s->rd_hi[r]) * s->it_hi[r];
        double sf = s->sf[r];
        s->e_lo[r] = sf * (s->rsl[r] + rl + s->rm_sl[r] * s->isl[r]);
        s->e_hi[r] = sf * (s->rsu[r] + rh + s->rm_su[r] * s->isu[r]);
        s->gam[r] = (rl - s->D_lo[r] * s->e_lo[r] * s->ieta_lo[r]) - (rh - s->D_hi[r] * s->e_hi[r] * s->ieta_hi[r]);
    }
    for (int k = 0; k <= NN; k++) {
        double *h = s->h + k * NW;
        const double *g = s->rs + k * NW, *gm = s->gam + k * NC;
        for (int i = 0; i < NU + NX; i++) h[i] = g[i] + gm[i];
        if (NG && k < NN) {
            gemv(NU, NG, s->DT + k * NU * NG, gm + NU + NX, h, 1);
            gemv(NX, NG, s->CT + k * NX * NG, gm + NU + NX, h + NU, 1);
        }
    }
}

/* the Newton direction: the reduced problem by the Riccati recursion, then the slacks and multipliers of every row */
static void solve_direction(solver *s, iterate *d) {
    ric_solve_lq(s, d);
    rows_of(s, d, s->dc); /* dc = a' dw (dynamics are affine: the constraint map is linear) */
    const iterate *it = &s->it;
    #pragma GCC ivdep /* the row arrays are distinct members */
    for (int r = 0; r < NR; r++) {
        double dc = s->dc[r];
        double dsl = -(s->e_lo[r] + s->sf[r] * s->D_lo[r] * dc) * s->ieta_lo[r];
        double dsu = -(s->e_hi[r] - s->sf[r] * s->D_hi[r] * dc) * s->ieta_hi[r];
        d->sl[r] = dsl; d->su[r] = dsu;
        d->l_sl[r] = -(s->rm_sl[r] + it->l_sl[r] * dsl) * s->isl[r];
        d->l_su[r] = -(s->rm_su[r] + it->l_su[r] * dsu) * s->isu[r];
        d->t_lo[r] = s->mlo[r] * (s->rd_lo[r] + dc + dsl);
        d->l_lo[r] = -(s->rm_lo[r] + it->l_lo[r] * d->t_lo[r]) * s->it_lo[r];
        d->t_hi[r] = s->mhi[r] * (s->rd_hi[r] - dc + dsu);
        d->l_hi[r] = -(s->rm_hi[r] + it->l_hi[r] * d->t_hi[r]) * s->it_hi[r];
    }
}

/* max(m, max_r -d[r] * iv[r]) over the NR rows, VW at a time */
SI double max_ratio(double m, const double *restrict d, const double *restrict iv) {
    vd acc = (vd){0.0} + m;
    int r = 0;
    for (; r + VW <= NR; r += VW) {
        vd q = -loadv(d + r) * loadv(iv + r);
        vi gt = q > acc; /* lane masks: all ones where q > acc */
        acc = (vd)((gt & (vi)q) | (~gt & (vi)acc));
    }
    double out = m;
    for (int i = 0; i < VW; i++) out = dmax(out, acc[i]);
    for (; r < NR; r++) out = dmax(out, -d[r] * iv[r]);
    return out;
}

/* largest alpha > 0 keeping every slack and multiplier >= 0 along d (1e30 when none limits it): 1 / max(-d / val) */
static double max_step(const solver *s, const iterate *d) {
    double m = 0.0;
    m = max_ratio(m, d->t_lo, s->it_lo); m = max_ratio(m, d->l_lo, s->il_lo);
    m = max_ratio(m, d->t_hi, s->it_hi); m = max_ratio(m, d->l_hi, s->il_hi);
    m = max_ratio(m, d->sl, s->isl); m = max_ratio(m, d->l_sl, s->il_sl);
    m = max_ratio(m, d->su, s->isu); m = max_ratio(m, d->l_su, s->il_su);
    return m > 1e-30 ? 1.0 / m : 1e30;
}

/* mean complementarity after a step alpha along d (masked sides and hard-row slacks contribute 0) */
static double mu_after(const solver *s, const iterate *d, double a) {
    const iterate *v = &s->it;
    double c = 0.0;
    for (int r = 0; r < NR; r++)
        c += (v->t_lo[r] + a * d->t_lo[r]) * (v->l_lo[r] + a * d->l_lo[r]) +
             (v->t_hi[r] + a * d->t_hi[r]) * (v->l_hi[r] + a * d->l_hi[r]) +
             (v->sl[r] + a * d->sl[r]) * (v->l_sl[r] + a * d->l_sl[r]) +
             (v->su[r] + a * d->su[r]) * (v->l_su[r] + a * d->l_su[r]);
    return s->ncomp ? c / s->ncomp : 0.0;
}

SI void axpy_iterate(iterate *v, const iterate *d, double a) {
    double *pv = (double *)v;
    const double *pd = (const double *)d;
    for (size_t i = 0; i < sizeof(iterate) / sizeof(double); i++) pv[i] += a * pd[i];
}

/* ---------------------------------------------------------------- start */
/* primal part: the guess (or zeros) with x_0 fixed; slacks: t = max(g, t_min), lam = mu0 / t; with `keep_duals` the
 * stored slacks and multipliers are kept (floored at t_min * 1e-3 so the start is interior) */
static void start(solver *s, int guess, int keep_duals) {
    iterate *v = &s->it;
    if (guess) {
        memcpy(v->x, s->in[I_x0], sizeof(v->x));
        memcpy(v->u, s->in[I_u0], sizeof(v->u));
    } else {
        memset(v->x, 0, sizeof(v->x));
        memset(v->u, 0, sizeof(v->u));
    }
    for (int i = 0; i < NX; i++) v->x[i] = s->in[I_lbx][i];
    if (keep_duals) { /* masks may have changed: masked sides and hard rows get their constants again */
        double fl = 1e-3 * s->t_min;
        for (int r = 0; r < NR; r++) {
            double ml = s->mlo[r], mh = s->mhi[r], sf = s->sf[r];
            v->t_lo[r] = ml ? dmax(v->t_lo[r], fl) : 1.0; v->l_lo[r] = ml ? dmax(v->l_lo[r], fl) : 0.0;
            v->t_hi[r] = mh ? dmax(v->t_hi[r], fl) : 1.0; v->l_hi[r] = mh ? dmax(v->l_hi[r], fl) : 0.0;
            v->sl[r] = sf ? dmax(v->sl[r], fl) : 1.0; v->l_sl[r] = sf ? dmax(v->l_sl[r], fl) : 0.0;
            v->su[r] = sf ? dmax(v->su[r], fl) : 1.0; v->l_su[r] = sf ? dmax(v->l_su[r], fl) : 0.0;
        }
        return;
    }
    memset(v->pi, 0, sizeof(v->pi));
    rows_of(s, v, s->c);
    for (int r = 0; r < NR; r++) {
        double sl = 1.0, su = 1.0, ml = s->mlo[r], mh = s->mhi[r], sf = s->sf[r];
        if (sf) {
            sl = ml ? dmax(s->lo[r] - s->c[r], 0.0) + s->t_min : s->t_min;
            su = mh ? dmax(s->c[r] - s->hi[r], 0.0) + s->t_min : s->t_min;
        }
        v->sl[r] = sl; v->su[r] = su;
        v->l_sl[r] = sf ? s->mu0 / sl : 0.0; v->l_su[r] = sf ? s->mu0 / su : 0.0;
        v->t_lo[r] = ml ? dmax(s->c[r] - s->lo[r] + sf * sl, s->t_min) : 1.0;
        v->t_hi[r] = mh ? dmax(s->hi[r] - s->c[r] + sf * su, s->t_min) : 1.0;
        v->l_lo[r] = ml ? s->mu0 / v->t_lo[r] : 0.0;
        v->l_hi[r] = mh ? s->mu0 / v->t_hi[r] : 0.0;
    }
}

/* ---------------------------------------------------------------- the interior-point loop */
/* status 0 solved, 1 iteration limit, 2 step too small, 3 non-finite iterate or singular reduced Hessian, 5 stopped
 * by 1, 2 or 3 within 100 x every tolerance (solved inaccurately) or stalled there: complementarity below 1e-2 x its
 * tolerance while the worst other residual (relative to its tolerance) fell by less than half in the last iteration.
 * Without that progress test a warm start, whose complementarity is tiny from the start, was declared stalled while
 * its residuals were still falling fast (UR10e NMPC: abandoned and repeated cold on 22 % of the steps). */
static int ipm(solver *s, int iter_max, int *iter) {
    double res[4], last_worst = INFINITY;
    *iter = 0;
    for (;;) {
        double mu = residuals(s, res);
        if (!(isfinite(res[0]) && isfinite(res[1]) && isfinite(res[2]) && isfinite(mu))) return 3;
        int done = res[3] <= s->tol_comp && (s->stop_mu_only || (res[0] <= s->tol_stat * s->g_scale &&
                                                                  res[1] <= s->tol_eq && res[2] <= s->tol_ineq));
        if (done) return 0;
        /* within 100 x every tolerance: usable if the next step cannot be taken (status 5, inaccurate) */
        int near = res[3] <= 1e2 * s->tol_comp && res[0] <= 1e2 * s->tol_stat * s->g_scale &&
                   res[1] <= 1e2 * s->tol_eq && res[2] <= 1e2 * s->tol_ineq;
        double worst = dmax(res[0] / (s->tol_stat * s->g_scale), dmax(res[1] / s->tol_eq, res[2] / s->tol_ineq));
        int stalled = near && res[3] < 1e-2 * s->tol_comp && *iter > 0 && worst > 0.5 * last_worst;
        last_worst = worst;
        if (*iter >= iter_max || stalled) return near ? 5 : 1;
        (*iter)++;
        weights(s);
        if (!ric_factorise(s)) return near ? 5 : 3;
        const iterate *v = &s->it;
        double sigma = s->sigma;
        if (s->pred_corr) { /* affine (predictor) direction, sigma from its complementarity */
            for (int r = 0; r < NR; r++) {
                s->rm_lo[r] = v->t_lo[r] * v->l_lo[r]; s->rm_hi[r] = v->t_hi[r] * v->l_hi[r];
                s->rm_sl[r] = v->sl[r] * v->l_sl[r]; s->rm_su[r] = v->su[r] * v->l_su[r];
            }
            reduced_gradient(s);
            solve_direction(s, &s->aff);
            double a = dmin(1.0, max_step(s, &s->aff));
            double ma = mu_after(s, &s->aff, a), ratio = mu > 0.0 ? ma / mu : 0.0;
            sigma = ratio * ratio * ratio;
        }
        const iterate *da = &s->aff;
        double sm = sigma * mu, pc = s->pred_corr ? 1.0 : 0.0;
        #pragma GCC ivdep /* the row arrays are distinct members */
        for (int r = 0; r < NR; r++) { /* t lam + pc dt_aff dlam_aff - sigma mu (0 on masked sides and hard rows) */
            s->rm_lo[r] = s->mlo[r] * (v->t_lo[r] * v->l_lo[r] + pc * da->t_lo[r] * da->l_lo[r] - sm);
            s->rm_hi[r] = s->mhi[r] * (v->t_hi[r] * v->l_hi[r] + pc * da->t_hi[r] * da->l_hi[r] - sm);
            s->rm_sl[r] = s->sf[r] * (v->sl[r] * v->l_sl[r] + pc * da->sl[r] * da->l_sl[r] - sm);
            s->rm_su[r] = s->sf[r] * (v->su[r] * v->l_su[r] + pc * da->su[r] * da->l_su[r] - sm);
        }
        reduced_gradient(s);
        solve_direction(s, &s->dir);
        double a = dmin(1.0, dmax(s->tau, 1.0 - mu) * max_step(s, &s->dir)); /* fraction to the boundary -> 1 as mu -> 0 */
        if (a < 1e-14) return near ? 5 : 2;
        axpy_iterate(&s->it, &s->dir, a);
    }
}

/* ---------------------------------------------------------------- interface (the same as hpipm_shim.c's) */
void gp_ric_free(solver *s) { free(s); }

/* opts_i: iter_max, warm_start, warm_iter_max, pred_corr, stop_mu_only; opts_d: tol_stat, tol_eq, tol_ineq,
 * tol_comp, mu0, t_min, tau (fraction to the boundary), sigma (centring without pred_corr). dims: the compiled ones,
 * checked (returns NULL on a mismatch or allocation failure). */
solver *gp_ric_create(int N, int nx, int nu, int ng, int softx, int softg, const int *opts_i, const double *opts_d) {
    if (N != NN || nx != NX || nu != NU || ng != NG || softx != SOFTX || softg != SOFTG) return NULL;
    solver *s = calloc(1, sizeof(solver));
    if (!s) return NULL;
    s->iter_max = opts_i[0]; s->warm_start = opts_i[1]; s->warm_iter_max = opts_i[2];
    s->pred_corr = opts_i[3]; s->stop_mu_only = opts_i[4];
    s->tol_stat = opts_d[0]; s->tol_eq = opts_d[1]; s->tol_ineq = opts_d[2]; s->tol_comp = opts_d[3];
    s->mu0 = opts_d[4]; s->t_min = opts_d[5]; s->tau = opts_d[6]; s->sigma = opts_d[7];
    return s;
}

/* 1 when the last solve ran the block recursion of riccati_blocks.c (compiled with blocks, structure held) */
int gp_ric_blocked(const solver *s) {
#if NBK > 1
    return s->blocked;
#else
    (void)s;
    return 0;
#endif
}

void gp_ric_bind(solver *s, double **in, int **idx, double **out) {
    for (int k = 0; k < N_IN; k++) s->in[k] = in[k];
    for (int k = 0; k < N_IDX; k++) s->idx[k] = idx[k];
    for (int k = 0; k < N_OUT; k++) s->out[k] = out[k];
}

/* fields: bits I_* = those inputs changed since the last solve; bit GUESS_BIT = primal guess from the x0/u0 arrays; bit PRIMAL_ONLY_BIT = with warm_start 2 do not start
 * from the stored slacks and multipliers. A warm_start 2 solve that fails within warm_iter_max iterations is
 * repeated from the primal guess alone (iter counts both). Returns the status (ipm(); 6: the x_0 rows do not fix x_0,
 * nothing solved); iter and obj out. */
int gp_ric_solve(solver *s, unsigned int fields, int *iter, double *obj) {
    *iter = 0;
    *obj = 0.0;
    for (int i = 0; i < NX; i++) /* x_0 is eliminated: its rows must fix it */
        if (s->in[I_lbx][i] != s->in[I_ubx][i]) return 6;
    ric_load_rows(s);
    const unsigned matrices = (1u << I_A) | (1u << I_B) | (1u << I_S) | (1u << I_C) | (1u << I_D);
    int changed = (fields & matrices) || !s->transposed;
    if (changed) { /* A', B', S', C', D' only when those changed */
        ric_transposes(s);
        s->transposed = 1;
    }
#if NBK > 1
    if (changed || (fields & ((1u << I_Q) | (1u << I_R)))) ric_load_blocks(s); /* structure held? (riccati_blocks.c) */
#endif
    int guess = s->warm_start >= 1 && (fields & (1u << GUESS_BIT));
    int dual = s->warm_start >= 2 && s->has_iterate && !(fields & (1u << PRIMAL_ONLY_BIT));
    int it = 0, status;
    start(s, guess, dual);
    status = ipm(s, dual ? s->warm_iter_max : s->iter_max, iter);
    if (dual && status != 0) {
        it = *iter;
        start(s, guess, 0);
        status = ipm(s, s->iter_max, iter);
    }
    *iter += it;
    s->has_iterate = status == 0;
    ric_write_solution(s, obj);
    return status;
}
