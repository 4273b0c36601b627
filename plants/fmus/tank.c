/* A tank filled by a pump through a valve and drained by gravity through an outlet (Torricelli):
 *   area dh/dt = k_pump dz(u) - outlet sqrt(2 g h),   dz(u) = max(u - dead_band, 0),
 * with the level held between 0 and the tank's height (above it, the water spills over). The
 * valve's dead band, the square-root outflow (a gain and a time constant that change with the
 * level) and the spill make it a nonlinear plant with an input dead zone. */
#include "model.h"

#define G_CM_S2 981.0

static void initial_states(const double *v, double *x) { x[0] = v[V_level_start]; }

static void derivatives(const double *v, const double *x, double *dx) {
    double h = x[0] > 0.0 ? x[0] : 0.0;
    double q_in = v[V_u] > v[V_dead_band] ? v[V_k_pump] * (v[V_u] - v[V_dead_band]) : 0.0;
    double q_out = v[V_outlet] * sqrt(2.0 * G_CM_S2 * h);
    dx[0] = (q_in - q_out) / v[V_area];
    if ((x[0] >= v[V_height] && dx[0] > 0.0) || (x[0] <= 0.0 && dx[0] < 0.0)) dx[0] = 0.0;
}

static void outputs(double *v, const double *x) {
    double h = x[0] < 0.0 ? 0.0 : (x[0] > v[V_height] ? v[V_height] : x[0]);
    v[V_level] = h;
    v[V_outflow] = v[V_outlet] * sqrt(2.0 * G_CM_S2 * h);
}

#include SLAVE  /* (model.h: the FMI 2.0 or 3.0 slave) */
