/* The kinematic reference-tracking vessel of model.h:
 *   u' = (u_ref - u) / t_speed
 *   r' = (sat(k_heading * wrap(psi_ref - psi), yaw_rate_max) - r) / t_yaw
 *   x' = u cos(psi), y' = u sin(psi), psi' = r
 * classical RK4 with the inputs held, internal_step at a time (the last step of a communication step shorter).
 * tests/system/test_plant_interface.py integrates the same equations in Python as the oracle. */
#include "model.h"

#include <math.h>
#include <stdio.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

static double wrap_pi(double a) {
    double w = fmod(a + M_PI, 2.0 * M_PI);
    if (w <= 0.0) w += 2.0 * M_PI;
    return w - M_PI;
}

static double sat(double x, double limit) { return x < -limit ? -limit : (x > limit ? limit : x); }

typedef struct { double x, y, psi, u, r; } State;

static State deriv(const ModelData *m, const State *s) {
    State d;
    d.u = (m->speed_ref - s->u) / m->t_speed;
    d.r = (sat(m->k_heading * wrap_pi(m->heading_ref - s->psi), m->yaw_rate_max) - s->r) / m->t_yaw;
    d.x = s->u * cos(s->psi);
    d.y = s->u * sin(s->psi);
    d.psi = s->r;
    return d;
}

static State axpy(const State *x, double a, const State *y) {
    State z = {x->x + a * y->x, x->y + a * y->y, x->psi + a * y->psi, x->u + a * y->u, x->r + a * y->r};
    return z;
}

static void rk4(ModelData *m, double dt) {
    State s = {m->x, m->y, m->psi, m->u, m->r};
    State k1 = deriv(m, &s);
    State s2 = axpy(&s, 0.5 * dt, &k1);
    State k2 = deriv(m, &s2);
    State s3 = axpy(&s, 0.5 * dt, &k2);
    State k3 = deriv(m, &s3);
    State s4 = axpy(&s, dt, &k3);
    State k4 = deriv(m, &s4);
    m->x += dt / 6.0 * (k1.x + 2.0 * k2.x + 2.0 * k3.x + k4.x);
    m->y += dt / 6.0 * (k1.y + 2.0 * k2.y + 2.0 * k3.y + k4.y);
    m->psi += dt / 6.0 * (k1.psi + 2.0 * k2.psi + 2.0 * k3.psi + k4.psi);
    m->u += dt / 6.0 * (k1.u + 2.0 * k2.u + 2.0 * k3.u + k4.u);
    m->r += dt / 6.0 * (k1.r + 2.0 * k2.r + 2.0 * k3.r + k4.r);
}

void model_outputs(ModelData *m) {
    m->heading = wrap_pi(m->psi);
    m->sway = 0.0;
}

void model_inputs_set(ModelData *m) { (void)m; }

int model_start(ModelData *m, char *msg, size_t msg_len) {
    if (!(m->t_speed > 0.0 && m->t_yaw > 0.0 && m->internal_step > 0.0)) {
        snprintf(msg, msg_len, "t_speed, t_yaw and internal_step must be > 0");
        return -1;
    }
    m->x = m->x_0;
    m->y = m->y_0;
    m->psi = m->psi_0;
    m->u = m->u_0;
    m->r = m->r_0;
    model_outputs(m);
    return 0;
}

int model_advance(ModelData *m, double h, char *msg, size_t msg_len) {
    if (!(h > 0.0)) {
        snprintf(msg, msg_len, "communication step size must be > 0 (got %g)", h);
        return -1;
    }
    const double dt = m->internal_step;
    long n = (long)floor(h / dt + 1e-9);
    double rest = h - (double)n * dt;
    for (long i = 0; i < n; i++) rk4(m, dt);
    if (rest > 1e-12 * dt) rk4(m, rest);
    m->time += h;
    model_outputs(m);
    return 0;
}
