/* The receding-horizon NME problem on a line, compiled: cost (7), its exact gradient and
 * Hessian in the Nc coordinates e_k = g^T nu_k, and the damped Newton solve of
 * testbed/rh_line.py, whose docstrings hold the mathematics. Python calls:
 *
 *   evaluate(c, G0, a, basis, b, e0, gD, dT, rho, trace_P0, E, J, grad, hess, derivatives)  (hess dense)
 *   solve(c, G0, a, basis, b, e0, gD, dT, rho, trace_P0, starts, tol, max_iter, e_out) -> (J, n_iter, converged)
 *   plan(c, G0, a, basis, nu, D, dT, rho, trace_P0, warm, has_warm, tol, max_iter, s_out) -> (converged, J, n_iter)
 *   step(theta_hat, P, nu, D, c, G, fit_mode, previous, has_previous, has_basis, a, W, rtol, margin_min, dT, rho,
 *        tol, max_iter, basis, G_out, n_seq) -> (status, J, n_iter)
 *
 * Arrays are C-contiguous float64 buffers (the Python side makes them so); outputs are
 * written into the buffers given. Index layout: p[3k+i], M[(k L + l) 9 + 3i + j],
 * hess[N j + j'], basis[4r + c] (column c = 3 is the null direction g).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define MERGE_RTOL 0.1        /* Newton points closer than this (relative) share a basin */
#define DECREMENT_FLOOR 1e-14 /* relative decrement at which the cost changes by round-off only */
#define ARMIJO 1e-4           /* sufficient decrease of the backtracking line search */
#define MIN_STEP 1e-10        /* smallest step fraction of the line search */
#define MAX_L 8               /* blocks of R^-1 (3 for a 3-axis measurement) */

typedef struct {
    int N, L;
    double *p, *M, *M2, *e_nominal;             /* N x 3, N x L x 9 (twice), N */
    double beta0[3], sigma0[MAX_L], w[MAX_L];   /* beta_0, t_l + alpha_0, 1 / a_l */
    double cnst, e0, gD, dT, rho;               /* trace P_0 + sum trace M_kl / a_l, ... */
    double *gb, *ga, *C, *v, *d, *s;            /* evaluation workspace */
    double *mem;
} Line;

static void line_free(Line *ln) { free(ln->mem); ln->mem = NULL; }

/* Set up the problem: p_k = V^T b_k, M_kl = (t_l I + Gamma_k)^-1 and M_kl^2, beta_0, sigma_0. */
static int line_init(Line *ln, int N, int L, double c, const double *G0, const double *a, const double *basis,
                     const double *b, double e0, double gD, double dT, double rho, double trace_P0) {
    double G0q[16], Gam[9], F[9];
    ln->N = N;
    ln->L = L;
    ln->mem = calloc((size_t)N * (3 + 18 * L + 1 + 3 + 1 + 9 + 3 + 1 + 1), sizeof(double));
    if (!ln->mem) return -1;
    double *m = ln->mem;
    ln->p = m; m += 3 * N;
    ln->M = m; m += 9 * N * L;
    ln->M2 = m; m += 9 * N * L;
    ln->e_nominal = m; m += N;
    ln->gb = m; m += 3 * N;
    ln->ga = m; m += N;
    ln->C = m; m += 9 * N;
    ln->v = m; m += 3 * N;
    ln->d = m; m += N;
    ln->s = m;
    ln->e0 = e0; ln->gD = gD; ln->dT = dT; ln->rho = rho;
    for (int k = 0; k < N; k++) {
        for (int i = 0; i < 3; i++) {
            double acc = 0.0;
            for (int r = 0; r < 4; r++) acc += b[4 * k + r] * basis[4 * r + i];
            ln->p[3 * k + i] = acc;
        }
        double acc = 0.0;
        for (int r = 0; r < 4; r++) acc += b[4 * k + r] * basis[4 * r + 3];
        ln->e_nominal[k] = acc;
    }
    for (int i = 0; i < 4; i++)
        for (int j = 0; j < 4; j++) {
            double acc = 0.0;
            for (int r = 0; r < 4; r++)
                for (int q = 0; q < 4; q++) acc += basis[4 * r + i] * G0[4 * r + q] * basis[4 * q + j];
            G0q[4 * i + j] = acc;
        }
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) Gam[3 * i + j] = G0q[4 * i + j];
    double trace_fixed = 0.0;
    for (int k = 0; k < N; k++) {
        const double *pk = ln->p + 3 * k;
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) Gam[3 * i + j] += pk[i] * pk[j];
        for (int l = 0; l < L; l++) {
            double *Mk = ln->M + 9 * (k * L + l), *M2k = ln->M2 + 9 * (k * L + l);
            memcpy(F, Gam, sizeof F);
            for (int i = 0; i < 3; i++) F[4 * i] += c / a[l];
            /* cofactors: F is positive definite with eigenvalues >= t_l, so this is well conditioned */
            for (int i = 0; i < 3; i++)
                for (int j = 0; j < 3; j++) {
                    int i1 = (i + 1) % 3, i2 = (i + 2) % 3, j1 = (j + 1) % 3, j2 = (j + 2) % 3;
                    Mk[3 * j + i] = F[3 * i1 + j1] * F[3 * i2 + j2] - F[3 * i1 + j2] * F[3 * i2 + j1];
                }
            double det = F[0] * Mk[0] + F[1] * Mk[3] + F[2] * Mk[6];
            for (int i = 0; i < 9; i++) Mk[i] /= det;
            for (int i = 0; i < 3; i++)
                for (int j = 0; j < 3; j++)
                    M2k[3 * i + j] = Mk[3 * i] * Mk[j] + Mk[3 * i + 1] * Mk[3 + j] + Mk[3 * i + 2] * Mk[6 + j];
            trace_fixed += (Mk[0] + Mk[4] + Mk[8]) / a[l];
        }
    }
    for (int i = 0; i < 3; i++) ln->beta0[i] = G0q[12 + i];
    for (int l = 0; l < L; l++) {
        ln->sigma0[l] = c / a[l] + G0q[15];
        ln->w[l] = 1.0 / a[l];
    }
    ln->cnst = trace_P0 + trace_fixed;
    return 0;
}

/* The Hessian in generator form (gen: 9 N doubles): for j < j', H_jj' = u_j . w_j' (minus pen where
 * j' = j + 1, the penalty), H_jj = dg_j, with u_j = (p_j, e_j) and w_m = (C_m p_m - e_m v_m,
 * e_m d_m - p_m . v_m), m = max(j, j'): rank-4 semiseparable plus tridiagonal. */
#define GEN_U(gen, j) ((gen) + 4 * (size_t)(j))
#define GEN_W(gen, N, j) ((gen) + 4 * (size_t)(N) + 4 * (size_t)(j))
#define GEN_D(gen, N) ((gen) + 8 * (size_t)(N))

/* Cost (7) at e (N); with derivatives also its gradient (N) and the Hessian's generators (gen). */
static double evaluate(Line *ln, const double *e, double *grad, double *gen, int derivatives) {
    const int N = ln->N, L = ln->L;
    double beta[3], y[3], z[3], u[3];
    memcpy(beta, ln->beta0, sizeof beta);
    double alpha = 0.0, J = ln->cnst;
    if (derivatives) memset(ln->gb, 0, sizeof(double) * (size_t)N * 18);  /* gb, ga, C, v, d: contiguous */
    for (int k = 0; k < N; k++) {
        const double *pk = ln->p + 3 * k;
        for (int i = 0; i < 3; i++) beta[i] += e[k] * pk[i];
        alpha += e[k] * e[k];
        for (int l = 0; l < L; l++) {
            const double *Mk = ln->M + 9 * (k * L + l), *M2k = ln->M2 + 9 * (k * L + l);
            double by = 0.0, yy = 0.0;
            for (int i = 0; i < 3; i++) {
                y[i] = Mk[3 * i] * beta[0] + Mk[3 * i + 1] * beta[1] + Mk[3 * i + 2] * beta[2];
                by += beta[i] * y[i];
                yy += y[i] * y[i];
            }
            double q = 1.0 / (ln->sigma0[l] + alpha - by);
            double kappa = (1.0 + yy) * q;
            J += ln->w[l] * kappa;
            if (!derivatives) continue;
            double c2 = 2.0 * ln->w[l] * q, c4 = 2.0 * c2 * q;
            for (int i = 0; i < 3; i++) {
                z[i] = M2k[3 * i] * beta[0] + M2k[3 * i + 1] * beta[1] + M2k[3 * i + 2] * beta[2];
                u[i] = z[i] + kappa * y[i];
                ln->gb[3 * k + i] += c2 * u[i];
                ln->v[3 * k + i] += c4 * (u[i] + kappa * y[i]);
            }
            ln->ga[k] += c2 * kappa;
            ln->d[k] += 2.0 * c4 * kappa;
            double *Ck = ln->C + 9 * k;
            for (int i = 0; i < 3; i++)
                for (int j = 0; j < 3; j++)
                    Ck[3 * i + j] += c2 * (M2k[3 * i + j] + kappa * Mk[3 * i + j]) + c4 * (u[i] * y[j] + y[i] * u[j]);
        }
    }
    /* rho |s|^2 with s_k = gD - (e_k - e_{k-1}) / dT, e_{-1} = e0 */
    double previous = ln->e0;
    for (int k = 0; k < N; k++) {
        ln->s[k] = ln->gD - (e[k] - previous) / ln->dT;
        previous = e[k];
        J += ln->rho * ln->s[k] * ln->s[k];
    }
    if (!derivatives) return J;
    for (int k = N - 2; k >= 0; k--) { /* sums over k >= m */
        for (int i = 0; i < 3; i++) {
            ln->gb[3 * k + i] += ln->gb[3 * (k + 1) + i];
            ln->v[3 * k + i] += ln->v[3 * (k + 1) + i];
        }
        for (int i = 0; i < 9; i++) ln->C[9 * k + i] += ln->C[9 * (k + 1) + i];
        ln->ga[k] += ln->ga[k + 1];
        ln->d[k] += ln->d[k + 1];
    }
    const double rho = ln->rho, dT = ln->dT, pen = 2.0 * rho / (dT * dT);
    for (int j = 0; j < N; j++) {
        const double *pj = ln->p + 3 * j, *Cj = ln->C + 9 * j, *vj = ln->v + 3 * j;
        double *u = GEN_U(gen, j), *w = GEN_W(gen, N, j), pv = pj[0] * vj[0] + pj[1] * vj[1] + pj[2] * vj[2];
        grad[j] = pj[0] * ln->gb[3 * j] + pj[1] * ln->gb[3 * j + 1] + pj[2] * ln->gb[3 * j + 2] - e[j] * ln->ga[j]
                  - 2.0 * rho * ln->s[j] / dT;
        if (j + 1 < N) grad[j] += 2.0 * rho * ln->s[j + 1] / dT;
        for (int i = 0; i < 3; i++) {
            u[i] = pj[i];
            w[i] = Cj[3 * i] * pj[0] + Cj[3 * i + 1] * pj[1] + Cj[3 * i + 2] * pj[2] - e[j] * vj[i];
        }
        u[3] = e[j];
        w[3] = e[j] * ln->d[j] - pv;
        GEN_D(gen, N)[j] = u[0] * w[0] + u[1] * w[1] + u[2] * w[2] + u[3] * w[3] + pen * (j + 1 < N ? 2.0 : 1.0)
                           - ln->ga[j];
    }
    return J;
}

/* The dense Hessian from its generators (for Python's value_grad_hess). */
static void dense_hessian(int N, const double *gen, double pen, double *hess) {
    for (int j = 0; j < N; j++) {
        const double *u = GEN_U(gen, j);
        hess[N * j + j] = GEN_D(gen, N)[j];
        for (int m = j + 1; m < N; m++) {
            const double *w = GEN_W(gen, N, m);
            hess[N * j + m] = hess[N * m + j] = u[0] * w[0] + u[1] * w[1] + u[2] * w[2] + u[3] * w[3]
                                                - (m == j + 1 ? pen : 0.0);
        }
    }
}

/* LDL^T of H + shift I in O(N), H in generator form, as a quasiseparable matrix: for i > j,
 * H_ij = P_i^T A^(i-j-1) Q_j with P_i = (w_i, 1), Q_j = (u_j, -pen), A = diag(1, 1, 1, 1, 0)
 * (the fifth component carries the penalty one step only). With S_j = A S_(j-1) A^T +
 * gamma_j g_j g_j^T: gamma_j = H_jj + shift - P_j^T S_(j-1) P_j, g_j = (Q_j - A S_(j-1) P_j) / gamma_j,
 * and L_ij = P_i^T A^(i-j-1) g_j (Eidelman & Gohberg's recursion, which is Cholesky's arithmetic
 * regrouped). Writes gamma (N) and g (5 N); returns whether every pivot was positive. */
static int ldl(int N, const double *gen, double pen, double shift, double *gamma, double *g) {
    double S[25] = {0}, P[5], SP[5];
    for (int j = 0; j < N; j++) {
        const double *u = GEN_U(gen, j), *w = GEN_W(gen, N, j);
        for (int i = 0; i < 4; i++) P[i] = w[i];
        P[4] = 1.0;
        double PSP = 0.0;
        for (int r = 0; r < 5; r++) {
            SP[r] = 0.0;
            for (int c = 0; c < 5; c++) SP[r] += S[5 * r + c] * P[c];
            PSP += P[r] * SP[r];
        }
        double gj = GEN_D(gen, N)[j] + shift - PSP;
        if (!(gj > 0.0)) return 0;
        gamma[j] = gj;
        double *gv = g + 5 * (size_t)j;
        for (int i = 0; i < 4; i++) gv[i] = (u[i] - SP[i]) / gj;
        gv[4] = -pen / gj; /* (A S P)_5 = 0 */
        for (int r = 0; r < 5; r++) /* S <- A S A^T + gamma g g^T */
            for (int c = 0; c < 5; c++)
                S[5 * r + c] = (r < 4 && c < 4 ? S[5 * r + c] : 0.0) + gj * gv[r] * gv[c];
    }
    return 1;
}

/* Newton step into step (N); returns whether the Hessian (generators gen) was positive
 * definite, the decrement -grad . step in *dec. Where it is not, the step solves
 * (H + tau I) step = -grad with the smallest tau of the sequence beta - min(diag), doubling,
 * that makes the matrix positive definite (Nocedal & Wright, Algorithm 3.3; beta = 1e-3
 * max |diag|): still a descent direction, so the line search can leave a saddle or a concave
 * region. work: 6 N doubles. O(N) throughout. */
static int newton_step(int N, const double *grad, const double *gen, double pen, double *step, double *dec,
                       double *work) {
    double *gamma = work, *g = work + N, z[5] = {0}, h[5] = {0};
    int pd = ldl(N, gen, pen, 0.0, gamma, g);
    if (!pd) {
        const double *dg = GEN_D(gen, N);
        double min_diag = INFINITY, max_diag = 0.0;
        for (int i = 0; i < N; i++) {
            min_diag = fmin(min_diag, dg[i]);
            max_diag = fmax(max_diag, fabs(dg[i]));
        }
        double beta = max_diag > 0.0 ? 1e-3 * max_diag : 1e-3;
        double tau = min_diag > 0.0 ? beta : beta - min_diag;
        for (int attempt = 0; attempt < 100 && !ldl(N, gen, pen, tau, gamma, g); attempt++) tau = fmax(2.0 * tau, beta);
    }
    for (int j = 0; j < N; j++) { /* L y = -grad, z_j = A z_(j-1) + g_j y_j; then D^-1 */
        const double *w = GEN_W(gen, N, j), *gv = g + 5 * (size_t)j;
        double y = -grad[j] - (w[0] * z[0] + w[1] * z[1] + w[2] * z[2] + w[3] * z[3] + z[4]);
        z[4] = 0.0;
        for (int r = 0; r < 5; r++) z[r] += gv[r] * y;
        step[j] = y / gamma[j];
    }
    for (int j = N - 1; j >= 0; j--) { /* L^T x = y, h_j = P_(j+1) x_(j+1) + A^T h_(j+1) */
        const double *gv = g + 5 * (size_t)j;
        step[j] -= gv[0] * h[0] + gv[1] * h[1] + gv[2] * h[2] + gv[3] * h[3] + gv[4] * h[4];
        const double *w = GEN_W(gen, N, j);
        for (int i = 0; i < 4; i++) h[i] += w[i] * step[j];
        h[4] = step[j];
    }
    *dec = 0.0;
    for (int i = 0; i < N; i++) *dec -= grad[i] * step[i];
    return pd;
}

static double sq_dist(int N, const double *a, const double *b) {
    double acc = 0.0;
    for (int i = 0; i < N; i++) acc += (a[i] - b[i]) * (a[i] - b[i]);
    return acc;
}

/* Damped Newton from the B rows of e (overwritten); the best point into e_out, its cost into
 * *J_out, Hessian evaluations into *n_iter; returns converged, or -1 if out of memory. */
static int solve(Line *ln, int B, double *e, double tol, int max_iter, double *e_out, double *J_out, int *n_iter) {
    const int N = ln->N;
    const double pen = 2.0 * ln->rho / (ln->dT * ln->dT);
    size_t NG = 9 * (size_t)N;      /* Hessian generators per candidate */
    size_t row = 2 * (size_t)N + 2; /* one survivor in the compaction buffer: e, step, J, dec */
    double *mem = malloc(sizeof(double) * ((size_t)B * (2 * N + NG + 4) + (size_t)(B + 1) * N + 3 * (size_t)N
                                           + (size_t)B * row + 6 * (size_t)N));
    int *order = malloc(sizeof(int) * (size_t)(2 * B));
    if (!mem || !order) {
        free(mem);
        free(order);
        return -1;
    }
    double *grad = mem, *gen = grad + (size_t)B * N, *step = gen + (size_t)B * NG, *J = step + (size_t)B * N;
    double *dec = J + B, *pred = dec + B, *pdv = pred + B, *heads = pdv + B, *best_dev = heads + (size_t)(B + 1) * N;
    double *trial = best_dev + N, *dev = trial + N, *tmp = dev + N, *work = tmp + (size_t)B * row;
    int *keep = order + B;
    int have_best = 0, n_active = B, it = 0;
    double best_pred = INFINITY;
    for (it = 1; it <= max_iter; it++) {
        int finite = 1;
        for (int b = 0; b < n_active; b++) {
            J[b] = evaluate(ln, e + (size_t)b * N, grad + (size_t)b * N, gen + (size_t)b * NG, 1);
            finite = finite && isfinite(J[b]);
        }
        if (!finite) break;
        for (int b = 0; b < n_active; b++) {
            pdv[b] = newton_step(N, grad + (size_t)b * N, gen + (size_t)b * NG, pen, step + (size_t)b * N, &dec[b],
                                 work);
            pred[b] = J[b] - 0.5 * dec[b];
        }
        for (int b = 0; b < n_active; b++) { /* stable insertion sort by predicted cost */
            int i = b;
            while (i > 0 && pred[order[i - 1]] > pred[b]) {
                order[i] = order[i - 1];
                i--;
            }
            order[i] = b;
        }
        int n_heads = 0, n_keep = 0;
        if (have_best) {
            memcpy(heads, best_dev, sizeof(double) * N);
            n_heads = 1;
        }
        double limit = it == 1 ? tol : fmax(tol * tol, DECREMENT_FLOOR);
        for (int o = 0; o < n_active; o++) {
            int b = order[o];
            if (pdv[b] != 0.0) {
                for (int i = 0; i < N; i++) dev[i] = e[(size_t)b * N + i] + step[(size_t)b * N + i] - ln->e_nominal[i];
                int same = 0;
                for (int h = 0; h < n_heads; h++) {
                    const double *ref = heads + (size_t)h * N;
                    double norm2 = 0.0;
                    for (int i = 0; i < N; i++) norm2 += ref[i] * ref[i];
                    if (sq_dist(N, dev, ref) <= MERGE_RTOL * MERGE_RTOL * norm2) same = 1;
                }
                if (same) continue; /* heads for a minimum already covered */
                memcpy(heads + (size_t)n_heads * N, dev, sizeof(double) * N);
                n_heads++;
                if (dec[b] <= limit * J[b]) {
                    if (!have_best || pred[b] < best_pred) {
                        best_pred = pred[b];
                        for (int i = 0; i < N; i++) e_out[i] = e[(size_t)b * N + i] + step[(size_t)b * N + i];
                        memcpy(best_dev, dev, sizeof(double) * N);
                        have_best = 1;
                    }
                    continue;
                }
            }
            keep[n_keep++] = b;
        }
        if (n_keep == 0) break;
        /* compact the survivors, in the order visited (not index order): through tmp */
        for (int i = 0; i < n_keep; i++) {
            int b = keep[i];
            memcpy(tmp + i * row, e + (size_t)b * N, sizeof(double) * N);
            memcpy(tmp + i * row + N, step + (size_t)b * N, sizeof(double) * N);
            tmp[i * row + 2 * N] = J[b];
            tmp[i * row + 2 * N + 1] = dec[b];
        }
        for (int i = 0; i < n_keep; i++) {
            memcpy(e + (size_t)i * N, tmp + i * row, sizeof(double) * N);
            memcpy(step + (size_t)i * N, tmp + i * row + N, sizeof(double) * N);
            J[i] = tmp[i * row + 2 * N];
            dec[i] = tmp[i * row + 2 * N + 1];
        }
        n_active = n_keep;
        for (int b = 0; b < n_active; b++) { /* Armijo backtracking by halving, each candidate on its own */
            double t = 1.0;
            for (;;) {
                for (int i = 0; i < N; i++) trial[i] = e[(size_t)b * N + i] + t * step[(size_t)b * N + i];
                double value = evaluate(ln, trial, NULL, NULL, 0);
                if (value <= J[b] - ARMIJO * t * dec[b] || t < MIN_STEP) break; /* NaN counts as no decrease */
                t *= 0.5;
            }
            memcpy(e + (size_t)b * N, trial, sizeof(double) * N);
        }
    }
    if (it > max_iter) it = max_iter;
    *n_iter = it;
    int converged = have_best;
    if (have_best) {
        *J_out = best_pred;
    } else {
        int b_best = 0;
        double J_best = NAN;
        for (int b = 0; b < n_active; b++) {
            double value = evaluate(ln, e + (size_t)b * N, NULL, NULL, 0);
            if (isfinite(value) && !(value >= J_best)) {
                b_best = b;
                J_best = value;
            }
        }
        if (!isfinite(J_best)) J_best = evaluate(ln, e, NULL, NULL, 0);
        memcpy(e_out, e + (size_t)b_best * N, sizeof(double) * N);
        *J_out = J_best;
    }
    free(mem);
    free(order);
    return converged;
}

/* e (2 x N) = rates of the excitations s and -s: (6) along g. */
static void mirrored_rates(const Line *ln, const double *s, double *e) {
    const int N = ln->N;
    double up = ln->e0, down = ln->e0;
    for (int k = 0; k < N; k++) {
        up += ln->dT * (ln->gD - s[k]);
        down += ln->dT * (ln->gD + s[k]);
        e[k] = up;
        e[N + k] = down;
    }
}

/* s (N) that produces the rates e (N). */
static void excitation(const Line *ln, const double *e, double *s) {
    double previous = ln->e0;
    for (int k = 0; k < ln->N; k++) {
        s[k] = ln->gD - (e[k] - previous) / ln->dT;
        previous = e[k];
    }
}

/* ---- Python bindings ---------------------------------------------------------------- */

/* A C-contiguous float64 buffer of n values (n < 0: any number, returned in *n). */
static int get_array(PyObject *obj, Py_ssize_t *n, int writable, const char *name, Py_buffer *view) {
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, view, flags) < 0) {
        PyErr_Clear();
        PyErr_Format(PyExc_ValueError, "%s must be a C-contiguous%s float64 array", name, writable ? " writable" : "");
        return -1;
    }
    const char *f = view->format ? view->format : "B";
    int is_double = view->itemsize == 8 && (!strcmp(f, "d") || !strcmp(f, "<d") || !strcmp(f, "=d") || !strcmp(f, "@d"));
    if (!is_double || (*n >= 0 && view->len != *n * 8)) {
        PyErr_Format(PyExc_ValueError, "%s must be a C-contiguous float64 array of %zd values", name, *n);
        PyBuffer_Release(view);
        return -1;
    }
    *n = view->len / 8;
    return 0;
}

#define MAX_BUFFERS 12
typedef struct {
    Py_buffer views[MAX_BUFFERS];
    int held;
} Buffers;

static double *take(Buffers *bs, PyObject *obj, Py_ssize_t *n, int writable, const char *name) {
    if (bs->held == MAX_BUFFERS || get_array(obj, n, writable, name, &bs->views[bs->held]) < 0) return NULL;
    return (double *)bs->views[bs->held++].buf;
}

static void release(Buffers *bs) {
    while (bs->held > 0) PyBuffer_Release(&bs->views[--bs->held]);
}

/* The problem from (c, G0, a, basis, b, e0, gD, dT, rho, trace_P0): N from b, L from a. */
static int line_from(Buffers *bs, Line *ln, double c, PyObject *oG0, PyObject *oa, PyObject *obasis, PyObject *ob,
                     double e0, double gD, double dT, double rho, double trace_P0) {
    Py_ssize_t n16 = 16, L = -1, nb = -1;
    double *G0 = take(bs, oG0, &n16, 0, "G0"), *a, *basis, *b;
    if (!G0 || !(a = take(bs, oa, &L, 0, "a"))) return -1;
    n16 = 16;
    if (!(basis = take(bs, obasis, &n16, 0, "basis")) || !(b = take(bs, ob, &nb, 0, "b"))) return -1;
    if (L < 1 || L > MAX_L || nb < 4 || nb % 4) {
        PyErr_Format(PyExc_ValueError, "need 1..%d blocks a and rates b of shape (N, 4), got %zd and %zd values",
                     MAX_L, L, nb);
        return -1;
    }
    if (line_init(ln, (int)(nb / 4), (int)L, c, G0, a, basis, b, e0, gD, dT, rho, trace_P0) < 0) {
        PyErr_NoMemory();
        return -1;
    }
    return 0;
}

static PyObject *py_evaluate(PyObject *self, PyObject *args) {
    double c, e0, gD, dT, rho, trace_P0;
    int derivatives;
    PyObject *oG0, *oa, *obasis, *ob, *oE, *oJ, *og, *oh;
    if (!PyArg_ParseTuple(args, "dOOOOdddddOOOOp", &c, &oG0, &oa, &obasis, &ob, &e0, &gD, &dT, &rho, &trace_P0, &oE,
                          &oJ, &og, &oh, &derivatives))
        return NULL;
    Buffers bs = {.held = 0};
    Line ln = {.mem = NULL};
    PyObject *result = NULL;
    double *gen = NULL;
    if (line_from(&bs, &ln, c, oG0, oa, obasis, ob, e0, gD, dT, rho, trace_P0) < 0) goto done;
    Py_ssize_t N = ln.N, nE = -1;
    double *E = take(&bs, oE, &nE, 0, "E");
    if (!E) goto done;
    if (nE % N) {
        PyErr_Format(PyExc_ValueError, "E must have rows of %zd rates", N);
        goto done;
    }
    Py_ssize_t B = nE / N, nJ = B, ng = B * N, nh = B * N * N;
    double *J = take(&bs, oJ, &nJ, 1, "J"), *grad = J ? take(&bs, og, &ng, 1, "grad") : NULL;
    double *hess = grad ? take(&bs, oh, &nh, 1, "hess") : NULL;
    if (!hess) goto done;
    if (!(gen = malloc(sizeof(double) * 9 * (size_t)N))) {
        PyErr_NoMemory();
        goto done;
    }
    for (Py_ssize_t r = 0; r < B; r++) {
        J[r] = evaluate(&ln, E + r * N, grad + r * N, gen, derivatives);
        if (derivatives) dense_hessian((int)N, gen, 2.0 * rho / (dT * dT), hess + r * N * N);
    }
    result = Py_None;
    Py_INCREF(result);
done:
    free(gen);
    line_free(&ln);
    release(&bs);
    return result;
}

static PyObject *py_solve(PyObject *self, PyObject *args) {
    double c, e0, gD, dT, rho, trace_P0, tol;
    int max_iter;
    PyObject *oG0, *oa, *obasis, *ob, *ostarts, *oout;
    if (!PyArg_ParseTuple(args, "dOOOOdddddOdiO", &c, &oG0, &oa, &obasis, &ob, &e0, &gD, &dT, &rho, &trace_P0,
                          &ostarts, &tol, &max_iter, &oout))
        return NULL;
    Buffers bs = {.held = 0};
    Line ln = {.mem = NULL};
    PyObject *result = NULL;
    double *starts = NULL;
    if (line_from(&bs, &ln, c, oG0, oa, obasis, ob, e0, gD, dT, rho, trace_P0) < 0) goto done;
    Py_ssize_t N = ln.N, n_starts = -1, n_out = N;
    double *given = take(&bs, ostarts, &n_starts, 0, "starts"), *out = given ? take(&bs, oout, &n_out, 1, "e_out") : NULL;
    if (!out) goto done;
    if (n_starts == 0 || n_starts % N || max_iter < 1) {
        PyErr_Format(PyExc_ValueError, "need starts with rows of %zd rates and max_iter >= 1", N);
        goto done;
    }
    if (!(starts = malloc(sizeof(double) * (size_t)n_starts))) {
        PyErr_NoMemory();
        goto done;
    }
    memcpy(starts, given, sizeof(double) * (size_t)n_starts);
    double J;
    int n_iter, converged = solve(&ln, (int)(n_starts / N), starts, tol, max_iter, out, &J, &n_iter);
    if (converged < 0) {
        PyErr_NoMemory();
        goto done;
    }
    result = Py_BuildValue("(diO)", J, n_iter, converged ? Py_True : Py_False);
done:
    free(starts);
    line_free(&ln);
    release(&bs);
    return result;
}

/* One receding-horizon plan on the line (nu, D: 4; warm: N x 4 or NULL), excitation into s (N):
 * the converged flag, or -1 without memory; the cost and the Hessian evaluations into *J, *n_iter. */
static int plan_core(int N, int L, double c, const double *G0, const double *a, const double *basis, const double *nu,
                     const double *D, double dT, double rho, double trace_P0, const double *warm, double tol,
                     int max_iter, double *s, double *J, int *n_iter) {
    Line ln = {.mem = NULL};
    double *mem = malloc(sizeof(double) * (size_t)(7 * N));
    int converged = -1, n_cold = 0;
    if (!mem) return -1;
    double *b = mem, *starts = b + 4 * N, *e_best = starts + 2 * N, e0 = 0.0, gD = 0.0;
    for (int r = 0; r < 4; r++) {
        e0 += basis[4 * r + 3] * nu[r];
        gD += basis[4 * r + 3] * D[r];
    }
    for (int k = 0; k < N; k++)
        for (int r = 0; r < 4; r++) b[4 * k + r] = nu[r] + (double)(k + 1) * dT * D[r];
    if (line_init(&ln, N, L, c, G0, a, basis, b, e0, gD, dT, rho, trace_P0) < 0) goto done;
    if (warm) { /* the previous solution, shifted, projected on g */
        for (int k = 0; k < N; k++) {
            s[k] = 0.0;
            for (int r = 0; r < 4; r++) s[k] += warm[4 * k + r] * basis[4 * r + 3];
        }
    } else { /* a cold solve from zero excitation gives the start */
        memcpy(starts, ln.e_nominal, sizeof(double) * (size_t)N);
        if (solve(&ln, 1, starts, tol, max_iter, e_best, J, &n_cold) < 0) goto done;
        excitation(&ln, e_best, s);
    }
    mirrored_rates(&ln, s, starts);
    converged = solve(&ln, 2, starts, tol, max_iter, e_best, J, n_iter);
    if (converged >= 0) {
        excitation(&ln, e_best, s);
        *n_iter += n_cold;
    }
done:
    free(mem);
    line_free(&ln);
    return converged;
}

static PyObject *py_plan(PyObject *self, PyObject *args) {
    double c, dT, rho, trace_P0, tol, J;
    int has_warm, max_iter, n_iter = 0;
    PyObject *oG0, *oa, *obasis, *onu, *oD, *owarm, *os;
    if (!PyArg_ParseTuple(args, "dOOOOOdddOpdiO", &c, &oG0, &oa, &obasis, &onu, &oD, &dT, &rho, &trace_P0, &owarm,
                          &has_warm, &tol, &max_iter, &os))
        return NULL;
    Buffers bs = {.held = 0};
    PyObject *result = NULL;
    Py_ssize_t N = -1, n4 = 4, n4b = 4, n16 = 16, L = -1;
    double *s = take(&bs, os, &N, 1, "s_out"), *nu, *D, *basis, *warm, *G0, *a;
    if (!s || !(nu = take(&bs, onu, &n4, 0, "nu")) || !(D = take(&bs, oD, &n4b, 0, "D"))) goto done;
    Py_ssize_t n_warm = 4 * N;
    if (!(basis = take(&bs, obasis, &n16, 0, "basis")) || !(warm = take(&bs, owarm, &n_warm, 0, "warm"))) goto done;
    n16 = 16;
    if (!(G0 = take(&bs, oG0, &n16, 0, "G0")) || !(a = take(&bs, oa, &L, 0, "a"))) goto done;
    if (N < 1 || L < 1 || L > MAX_L || max_iter < 1) {
        PyErr_Format(PyExc_ValueError, "need a horizon >= 1, 1..%d blocks a and max_iter >= 1", MAX_L);
        goto done;
    }
    int converged = plan_core((int)N, (int)L, c, G0, a, basis, nu, D, dT, rho, trace_P0, has_warm ? warm : NULL, tol,
                              max_iter, s, &J, &n_iter);
    if (converged < 0)
        PyErr_NoMemory();
    else
        result = Py_BuildValue("(Odi)", converged ? Py_True : Py_False, J, n_iter);
done:
    release(&bs);
    return result;
}

/* Orthonormal [V, g] (basis[4r + c]) from the four estimated axes (theta: a_i = theta[3i .. 3i+2]):
 * g the unit null vector of A = [a_1 .. a_4] from its signed 3 x 3 minors m (A m = 0, |m|^2 =
 * det(A A^T)), V the other columns of the Householder reflection that maps e_4 to g. 0 (and
 * basis untouched) where |m|^2 <= margin_min^2 |A|_F^6 / 4 or is not finite: the margin of
 * testbed.geometry.nullspace_projector, which guarantees s_3 / s_1 >= margin_min. */
static int closed_form_basis(const double *theta, double margin_min, double *basis) {
    const double *a0 = theta, *a1 = theta + 3, *a2 = theta + 6, *a3 = theta + 9;
    double c23[3] = {a2[1] * a3[2] - a2[2] * a3[1], a2[2] * a3[0] - a2[0] * a3[2], a2[0] * a3[1] - a2[1] * a3[0]};
    double c01[3] = {a0[1] * a1[2] - a0[2] * a1[1], a0[2] * a1[0] - a0[0] * a1[2], a0[0] * a1[1] - a0[1] * a1[0]};
    double m[4] = {a1[0] * c23[0] + a1[1] * c23[1] + a1[2] * c23[2], -(a0[0] * c23[0] + a0[1] * c23[1] + a0[2] * c23[2]),
                   c01[0] * a3[0] + c01[1] * a3[1] + c01[2] * a3[2], -(c01[0] * a2[0] + c01[1] * a2[1] + c01[2] * a2[2])};
    double mm = 0.0, AA = 0.0;
    for (int r = 0; r < 4; r++) mm += m[r] * m[r];
    for (int i = 0; i < 12; i++) AA += theta[i] * theta[i];
    if (!(mm > margin_min * margin_min * AA * AA * AA / 4.0) || !isfinite(mm)) return 0;
    /* v = sign(g_4) g + e_4 (no cancellation); H = I - 2 v v^T / |v|^2, |v|^2 = 2 v_4, H e_4 = -sign(g_4) g */
    double inv = (m[3] >= 0.0 ? 1.0 : -1.0) / sqrt(mm), v[4];
    for (int r = 0; r < 4; r++) v[r] = m[r] * inv;
    v[3] += 1.0;
    for (int r = 0; r < 4; r++)
        for (int col = 0; col < 4; col++) basis[4 * r + col] = (r == col) - v[r] * v[col] / v[3];
    return 1;
}

/* |P (c I + G kron W) - I|_F <= rtol for P (12 x 12), G (4 x 4), W (3 x 3): the acceptance test
 * of estimators.covariance.KronInformation (0 for NaN). */
static int kron_accepts(const double *P, double c, const double *G, const double *W, double rtol) {
    double Lam[144], ss = 0.0;
    for (int ab = 0; ab < 16; ab++)
        for (int ij = 0; ij < 9; ij++) {
            int a = ab / 4, b = ab % 4, i = ij / 3, j = ij % 3;
            Lam[12 * (3 * a + i) + 3 * b + j] = G[ab] * W[ij];
        }
    for (int i = 0; i < 12; i++) Lam[13 * i] += c;
    for (int r = 0; r < 12; r++)
        for (int col = 0; col < 12; col++) {
            double x = -(double)(r == col);
            for (int k = 0; k < 12; k++) x += P[12 * r + k] * Lam[12 * k + col];
            ss += x * x;
        }
    return ss <= rtol * rtol;
}

enum { PLANNED, NOT_CONVERGED, NEEDS_FIT, NO_CLOSED_FORM };
enum { FIT_GIVEN, FIT_PREVIOUS, FIT_NONE };

static PyObject *py_step(PyObject *self, PyObject *args) {
    double c, rtol, margin_min, dT, rho, tol, J = NAN;
    int fit_mode, has_previous, has_basis, max_iter, n_iter = 0, status = NEEDS_FIT;
    PyObject *otheta, *oP, *onu, *oD, *oG, *oprevious, *oa, *oW, *obasis, *oG_out, *on_seq;
    if (!PyArg_ParseTuple(args, "OOOOdOiOppOOdddddiOOO", &otheta, &oP, &onu, &oD, &c, &oG, &fit_mode, &oprevious,
                          &has_previous, &has_basis, &oa, &oW, &rtol, &margin_min, &dT, &rho, &tol, &max_iter, &obasis,
                          &oG_out, &on_seq))
        return NULL;
    Buffers bs = {.held = 0};
    PyObject *result = NULL;
    Py_ssize_t n12 = 12, n144 = 144, n4 = 4, n4b = 4, n16 = 16, n16b = 16, n16c = 16, n9 = 9, L = -1, NS = -1;
    double *theta, *P, *nu, *D, *G, *previous, *a, *W, *basis, *G_out, *n_seq;
    if (!(theta = take(&bs, otheta, &n12, 0, "theta_hat")) || !(P = take(&bs, oP, &n144, 0, "P")) ||
        !(nu = take(&bs, onu, &n4, 0, "nu")) || !(D = take(&bs, oD, &n4b, 0, "D")) ||
        !(G = take(&bs, oG, &n16, 0, "G")) || !(a = take(&bs, oa, &L, 0, "a")) || !(W = take(&bs, oW, &n9, 0, "W")) ||
        !(basis = take(&bs, obasis, &n16b, 1, "basis")) || !(G_out = take(&bs, oG_out, &n16c, 1, "G_out")) ||
        !(n_seq = take(&bs, on_seq, &NS, 1, "n_seq")))
        goto done;
    Py_ssize_t n_previous = NS, N = NS / 4;
    if (!(previous = take(&bs, oprevious, &n_previous, 0, "previous"))) goto done;
    if (N < 1 || NS % 4 || L < 1 || L > MAX_L || max_iter < 1 || fit_mode < FIT_GIVEN || fit_mode > FIT_NONE) {
        PyErr_Format(PyExc_ValueError, "need n_seq of shape (N >= 1, 4), 1..%d blocks a, max_iter >= 1 and a fit mode "
                     "0..2", MAX_L);
        goto done;
    }
    if (!has_basis && !closed_form_basis(theta, margin_min, basis)) {
        status = NO_CLOSED_FORM;
        goto report;
    }
    if (fit_mode == FIT_NONE) goto report;
    for (int i = 0; i < 4; i++)
        for (int j = 0; j < 4; j++) G_out[4 * i + j] = G[4 * i + j] + (fit_mode == FIT_PREVIOUS ? nu[i] * nu[j] : 0.0);
    if (fit_mode == FIT_PREVIOUS && !kron_accepts(P, c, G_out, W, rtol)) goto report;
    double trace_P0 = 0.0, *s = malloc(sizeof(double) * (size_t)(5 * N)), *shifted = s + N;
    if (!s) {
        PyErr_NoMemory();
        goto done;
    }
    for (int i = 0; i < 12; i++) trace_P0 += P[13 * i];
    /* The warm start: the previous solution shifted by one step, its last step repeated. */
    for (Py_ssize_t k = 0; k < N; k++) memcpy(shifted + 4 * k, previous + 4 * (k + 1 < N ? k + 1 : N - 1), 4 * sizeof(double));
    int converged = plan_core((int)N, (int)L, c, G_out, a, basis, nu, D, dT, rho, trace_P0, has_previous ? shifted : NULL,
                              tol, max_iter, s, &J, &n_iter);
    if (converged >= 0)
        for (Py_ssize_t k = 0; k < N; k++)
            for (int r = 0; r < 4; r++) n_seq[4 * k + r] = s[k] * basis[4 * r + 3];
    free(s);
    if (converged < 0) {
        PyErr_NoMemory();
        goto done;
    }
    status = converged ? PLANNED : NOT_CONVERGED;
report:
    result = Py_BuildValue("(idi)", status, J, n_iter);
done:
    release(&bs);
    return result;
}

static PyMethodDef methods[] = {
    {"evaluate", py_evaluate, METH_VARARGS,
     "evaluate(c, G0, a, basis, b, e0, gD, dT, rho, trace_P0, E, J, grad, hess, derivatives): cost (7) of each "
     "row of E into J; with derivatives also gradients and Hessians into grad and hess."},
    {"solve", py_solve, METH_VARARGS,
     "solve(c, G0, a, basis, b, e0, gD, dT, rho, trace_P0, starts, tol, max_iter, e_out) -> (J, n_iter, "
     "converged): damped Newton from the rows of starts, best point into e_out."},
    {"plan", py_plan, METH_VARARGS,
     "plan(c, G0, a, basis, nu, D, dT, rho, trace_P0, warm, has_warm, tol, max_iter, s_out) -> (converged, J, "
     "n_iter): one receding-horizon plan on the line, excitation s into s_out."},
    {"step", py_step, METH_VARARGS,
     "step(theta_hat, P, nu, D, c, G, fit_mode, previous, has_previous, has_basis, a, W, rtol, margin_min, dT, rho, tol, "
     "max_iter, basis, G_out, n_seq) -> (status, J, n_iter): the planner's whole Newton-path call (see "
     "testbed.planning.rh_line.LineStep)."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_rh_line",
                                    "Compiled kernel of testbed.planning.rh_line (see there).", -1, methods};

PyMODINIT_FUNC PyInit__rh_line(void) { return PyModule_Create(&module); }
