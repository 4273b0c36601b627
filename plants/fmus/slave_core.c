/* The FMI-neutral core of the project's FMUs: the variables v (by value reference), the continuous
 * states x, classical Runge-Kutta (RK4) in equal sub-steps no longer than the variable max_step.
 * A model file defines initial_states, derivatives and outputs (see fmi2_slave.c) and includes,
 * through model.h's SLAVE, the FMI 2.0 or 3.0 slave that includes this file. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    double v[NV];
    double x[NX > 0 ? NX : 1];
    double t;
    int initialised;
} Core;

static void core_start(Core *c) {
    memcpy(c->v, START, sizeof(START));
    memset(c->x, 0, sizeof(c->x));
    c->t = 0.0;
    c->initialised = 0;
}

/* Each returns NULL, or what went wrong. */
static const char *core_init(Core *c) {
    if (!(c->v[V_max_step] > 0.0)) return "max_step must be positive";
    initial_states(c->v, c->x);
    outputs(c->v, c->x);
    c->initialised = 1;
    return NULL;
}

static const char *core_get(const Core *c, const unsigned int vr[], size_t n, double value[]) {
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == NV) { value[i] = c->t; continue; }  /* (FMI 3.0's independent variable, time) */
        if (vr[i] >= NV) return "unknown value reference";
        value[i] = c->v[vr[i]];
    }
    return NULL;
}

static const char *core_set(Core *c, const unsigned int vr[], size_t n, const double value[]) {
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= NV) return "unknown value reference";
        if (c->initialised && !SETTABLE_AFTER_INIT[vr[i]]) return "a parameter is fixed after initialisation";
        c->v[vr[i]] = value[i];
    }
    return NULL;
}

static void rk4(Core *c, double h) {
    double k1[NX], k2[NX], k3[NX], k4[NX], xt[NX];
    int i;
    derivatives(c->v, c->x, k1);
    for (i = 0; i < NX; i++) xt[i] = c->x[i] + 0.5 * h * k1[i];
    derivatives(c->v, xt, k2);
    for (i = 0; i < NX; i++) xt[i] = c->x[i] + 0.5 * h * k2[i];
    derivatives(c->v, xt, k3);
    for (i = 0; i < NX; i++) xt[i] = c->x[i] + h * k3[i];
    derivatives(c->v, xt, k4);
    for (i = 0; i < NX; i++) c->x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

static const char *core_step(Core *c, double t, double h) {
    if (!c->initialised) return "doStep before initialisation";
    if (h <= 0.0) return "the step size must be positive";
    int n = (int)ceil(h / c->v[V_max_step] - 1e-9);
    if (n < 1) n = 1;
    for (int k = 0; k < n; k++) rk4(c, h / n);
    for (int i = 0; i < NX; i++) if (!isfinite(c->x[i])) return "the state is not finite";
    outputs(c->v, c->x);
    c->t = t + h;
    return NULL;
}
