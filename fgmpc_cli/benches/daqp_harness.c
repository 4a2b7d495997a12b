/* DAQP's C library driven in-process for `cargo bench -p fgmpc --bench qp_solvers -- constrained`
 * (through qp_peers.py's "daqp_soft_c" job) and `cargo bench -p fgmpc --bench horizon_scaling`
 * (its "daqp_c" job: the box QP, every constraint a simple bound, no soft weights): the same
 * calls the Python interface makes (setup_daqp_main, daqp_set_soft_weights when a weight is not
 * zero, then per QP daqp_update_ldp with f and both bounds, daqp_solve), but each warm-started
 * sample timed here, with CLOCK_MONOTONIC around the update and the solve together: DAQP's own
 * clock (`solve_time`, also printed) starts after the update, which forms v = R^-T f and
 * d = b + M v, work our solver's time includes.
 *
 *   daqp_harness IN OUT
 *
 * IN (whitespace-separated numbers):
 *   n m ms mode passes qps eps          mode 0 cold (set up for every QP), 1 warm
 *   H (n*n, row-major)  A ((m-ms)*n, row-major)  sense (m ints)
 *   rho_l rho_u w_l w_u (m each)
 *   per QP: f (n) bupper (m) blower (m)
 * OUT: "clock_us C" (the median cost of an empty pair of clock readings, subtracted from every
 * t_us as the bench subtracts its own timer's from our rows), then per pass: "pass P", per QP
 * "t_us own_us iterations exitflag", setup times as "setup_us" lines; at the end the last
 * pass's points, "x" and n numbers per QP.
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "api.h"
#include "utils.h"

static double now_us(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec * 1e6 + (double)t.tv_nsec * 1e-3;
}

static int compare(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* The median cost of reading the clock twice around nothing. */
static double clock_pair_us(void) {
    enum { PAIRS = 10001 };
    static double t[PAIRS];
    for (int i = 0; i < PAIRS; i++) {
        double t0 = now_us();
        t[i] = now_us() - t0;
    }
    qsort(t, PAIRS, sizeof(double), compare);
    return t[PAIRS / 2];
}

static FILE *in;

static void fail(const char *what) {
    fprintf(stderr, "daqp_harness: %s\n", what);
    exit(2);
}

static double *read_doubles(int count) {
    double *v = malloc(sizeof(double) * (size_t)(count > 0 ? count : 1));
    if (!v) fail("out of memory");
    for (int i = 0; i < count; i++)
        if (fscanf(in, "%lf", &v[i]) != 1) fail("short input (numbers)");
    return v;
}

static int *read_ints(int count) {
    int *v = malloc(sizeof(int) * (size_t)(count > 0 ? count : 1));
    if (!v) fail("out of memory");
    for (int i = 0; i < count; i++)
        if (fscanf(in, "%d", &v[i]) != 1) fail("short input (integers)");
    return v;
}

/* A fresh workspace set up on QP k, with the job's settings and soft weights. */
static DAQPWorkspace *setup(DAQPProblem *qp, double eps, double *rl, double *ru, double *wl,
                            double *wu, double *setup_us) {
    DAQPWorkspace *work = calloc(1, sizeof(DAQPWorkspace));
    if (!work) fail("out of memory");
    allocate_daqp_settings(work);
    DAQPSettings settings = *work->settings;
    settings.primal_tol = eps;
    settings.dual_tol = eps;
    *work->settings = settings;
    c_float t = 0;
    int flag = setup_daqp_main(qp, work, &t, 0);
    if (flag < 0) fail("setup_daqp_main failed");
    *work->settings = settings;
    int soft = 0;
    for (int i = 0; i < qp->m; i++) soft |= wl[i] != 0.0 || wu[i] != 0.0;
    if (soft && !daqp_set_soft_weights(work, rl, ru, wl, wu)) fail("no per-constraint soft weights");
    *setup_us = t * 1e6;
    return work;
}

static void release(DAQPWorkspace *work) {
    free_daqp_workspace(work);
    free_daqp_ldp(work);
    free(work);
}

int main(int argc, char **argv) {
    if (argc != 3) fail("usage: daqp_harness IN OUT");
    in = fopen(argv[1], "r");
    if (!in) fail("cannot open IN");
    int n, m, ms, mode, passes, qps;
    double eps;
    if (fscanf(in, "%d %d %d %d %d %d %lf", &n, &m, &ms, &mode, &passes, &qps, &eps) != 7)
        fail("bad header");
    double *H = read_doubles(n * n);
    double *A = read_doubles((m - ms) * n);
    int *sense = read_ints(m);
    double *rl = read_doubles(m), *ru = read_doubles(m), *wl = read_doubles(m),
           *wu = read_doubles(m);
    double **f = malloc(sizeof(double *) * (size_t)qps);
    double **bu = malloc(sizeof(double *) * (size_t)qps);
    double **bl = malloc(sizeof(double *) * (size_t)qps);
    for (int k = 0; k < qps; k++) {
        f[k] = read_doubles(n);
        bu[k] = read_doubles(m);
        bl[k] = read_doubles(m);
    }
    fclose(in);
    FILE *out = fopen(argv[2], "w");
    if (!out) fail("cannot open OUT");
    double clock_us = clock_pair_us();
    fprintf(out, "clock_us %.6f\n", clock_us);
    double *x = malloc(sizeof(double) * (size_t)n * (size_t)qps);
    double *lam = malloc(sizeof(double) * (size_t)m);
    /* The problem as the Python interface builds it; sense is copied for every setup (DAQP
     * keeps its own working state). */
    int *sense_copy = malloc(sizeof(int) * (size_t)m);
    DAQPProblem qp = {n, m, ms, H, f[0], A, bu[0], bl[0], sense_copy, NULL, 0, 0};
    for (int p = 0; p < passes; p++) {
        DAQPWorkspace *work = NULL;
        fprintf(out, "pass %d\n", p);
        for (int k = 0; k < qps; k++) {
            double t_us, own_us, setup_us;
            DAQPResult res = {&x[(size_t)k * (size_t)n], lam, 0, 0, 0, 0, 0, 0, 0};
            if (mode == 0 || k == 0) {
                if (work) release(work);
                memcpy(sense_copy, sense, sizeof(int) * (size_t)m);
                qp.f = f[k];
                qp.bupper = bu[k];
                qp.blower = bl[k];
                work = setup(&qp, eps, rl, ru, wl, wu, &setup_us);
                fprintf(out, "setup_us %.6f\n", setup_us);
                double t0 = now_us();
                daqp_solve(&res, work);
                t_us = now_us() - t0;
            } else {
                qp.f = f[k];
                qp.bupper = bu[k];
                qp.blower = bl[k];
                double t0 = now_us();
                if (daqp_update_ldp(DAQP_UPDATE_v | DAQP_UPDATE_d, work, &qp) < 0)
                    fail("daqp_update_ldp failed");
                daqp_solve(&res, work);
                t_us = now_us() - t0;
            }
            own_us = res.solve_time * 1e6;
            t_us = t_us > clock_us ? t_us - clock_us : 0.0;
            fprintf(out, "%.6f %.6f %d %d\n", t_us, own_us, res.iter, res.exitflag);
        }
        if (work) release(work);
    }
    for (int k = 0; k < qps; k++) {
        fprintf(out, "x");
        for (int i = 0; i < n; i++) fprintf(out, " %.17g", x[(size_t)k * (size_t)n + i]);
        fprintf(out, "\n");
    }
    fclose(out);
    return 0;
}
