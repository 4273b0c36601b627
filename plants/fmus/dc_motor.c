/* Geared DC motor speed loop, the physics of the V-Tiger paper's section 4 set-up (the values are
 * those of plants/dc_motor.py): the armature lag tau_elec, the mechanical lag tau_mech and the
 * F/V converter's smoothing tau_fv in series, driven by the voltage beyond the Coulomb friction
 * (a dead band of +-friction_v); the shaft's angle is its integral (a position servo with a dead zone,
 * as the ultrasonic motor of the M-VRFT-D paper is). The PWM, the ADC and the noise are the pipeline's (plant=fmu). */
#include "model.h"

static double drive(const double *v) {
    double u = v[V_u], f = v[V_friction_v];
    return u > f ? u - f : (u < -f ? u + f : 0.0);
}

static void initial_states(const double *v, double *x) { (void)v; x[0] = x[1] = x[2] = x[3] = 0.0; }

static void derivatives(const double *v, const double *x, double *dx) {
    dx[0] = (drive(v) - x[0]) / v[V_tau_elec];            /* armature */
    dx[1] = (v[V_gain] * x[0] - x[1]) / v[V_tau_mech];    /* shaft speed, rpm */
    dx[2] = (x[1] - x[2]) / v[V_tau_fv];                  /* F/V converter */
    dx[3] = 6.0 * x[1];                                   /* output-shaft angle, deg (1 rpm = 6 deg/s) */
}

static void outputs(double *v, const double *x) { v[V_shaft_speed] = x[1]; v[V_speed] = x[2]; v[V_angle] = x[3]; }

#include SLAVE  /* (model.h: the FMI 2.0 or 3.0 slave) */
