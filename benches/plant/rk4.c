/* Plain C RK4 of the two-link arm, the reference loop for the plant's Rust integrator
 * (src/arm/examples/rk4_timing.rs runs the same ODE, the same RK4 with 40 substeps per
 * 0.01 s step and the same torque): M(q) q'' + c(q, q') + G(q) + diag(b) q' = tau with
 * the formulas of src/arm/src/dynamics.rs and Table 1 of the paper. Built and run by
 * benches/plant/bench_plant.py (gcc -O2). Prints the best of REPEATS runs and the final
 * state as JSON. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

static const double m1 = 50.0, m2 = 150.0, l1 = 1.0, lc1 = 0.5, lc2 = 0.8, i1 = 5.0,
                    i2 = 50.0, g = 9.81, b1 = 10.0, b2 = 5.0;

static void acceleration(const double q[2], const double v[2], const double tau[2],
                         double a[2]) {
    double k = m2 * l1 * lc2 * cos(q[1]);
    double m22 = m2 * lc2 * lc2 + i2;
    double m12 = m22 + k;
    double m11 = m1 * lc1 * lc1 + m2 * l1 * l1 + i1 + m22 + 2.0 * k;
    double h = m2 * l1 * lc2 * sin(q[1]);
    double c1 = -h * (2.0 * v[0] * v[1] + v[1] * v[1]), c2 = h * v[0] * v[0];
    double ga = g * (m1 * lc1 + m2 * l1), gb = g * m2 * lc2, c12 = cos(q[0] + q[1]);
    double r1 = tau[0] - c1 - (ga * cos(q[0]) + gb * c12) - b1 * v[0];
    double r2 = tau[1] - c2 - gb * c12 - b2 * v[1];
    /* LDL^T of the SPD 2x2 mass matrix. */
    double l = m12 / m11, d2 = m22 - l * m12;
    double x2 = (r2 - l * r1) / d2;
    a[0] = r1 / m11 - l * x2;
    a[1] = x2;
}

static void rk4(double s[4], const double tau[2], double dt) {
    double q[2] = {s[0], s[1]}, v[2] = {s[2], s[3]}, half = 0.5 * dt;
    double a1[2], a2[2], a3[2], a4[2], q2[2], v2[2], q3[2], v3[2], q4[2], v4[2];
    acceleration(q, v, tau, a1);
    for (int i = 0; i < 2; i++) { q2[i] = q[i] + v[i] * half; v2[i] = v[i] + a1[i] * half; }
    acceleration(q2, v2, tau, a2);
    for (int i = 0; i < 2; i++) { q3[i] = q[i] + v2[i] * half; v3[i] = v[i] + a2[i] * half; }
    acceleration(q3, v3, tau, a3);
    for (int i = 0; i < 2; i++) { q4[i] = q[i] + v3[i] * dt; v4[i] = v[i] + a3[i] * dt; }
    acceleration(q4, v4, tau, a4);
    double sixth = dt / 6.0;
    for (int i = 0; i < 2; i++) {
        s[i] = q[i] + (v[i] + (v2[i] + v3[i]) * 2.0 + v4[i]) * sixth;
        s[2 + i] = v[i] + (a1[i] + (a2[i] + a3[i]) * 2.0 + a4[i]) * sixth;
    }
}

static void run(double s[4]) {
    s[0] = -1.2; s[1] = 0.4; s[2] = 0.8; s[3] = -1.5;
    for (int k = 0; k < 1000; k++) {
        double t = k * 0.01;
        double tau[2] = {150.0 * sin(0.7 * t) + 400.0, -60.0 * cos(1.3 * t)};
        for (int n = 0; n < 40; n++) rk4(s, tau, 0.01 / 40.0);
    }
}

int main(int argc, char **argv) {
    int repeats = argc > 1 ? atoi(argv[1]) : 20;
    double s[4], best = 1e300;
    run(s);
    for (int r = 0; r < repeats; r++) {
        struct timespec t0, t1;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        run(s);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        double dt = (t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec);
        if (dt < best) best = dt;
    }
    printf("{\"best_seconds\": %e, \"final_state\": [%.17e, %.17e, %.17e, %.17e]}\n", best,
           s[0], s[1], s[2], s[3]);
    return 0;
}
