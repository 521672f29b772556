/* Odin/Frigg hull and linked water jets, thesis chapter 3.
 *
 * Hull: M nu_r' + C_RB(nu_r) nu_r + C_A(nu_r) nu_r + D(nu_r) nu_r = tau          (3.1b, 3.3-3.6)
 *       eta' = R(psi) nu_r + [V_c cos(beta_c), V_c sin(beta_c), 0]^T              (3.1a, 3.8)
 * written in the velocity relative to a constant irrotational current (Fossen 2011, ch. 10). For
 * C_RB of (3.4b) M_RB nu' + C_RB(nu) nu == M_RB nu_r' + C_RB(nu_r) nu_r holds exactly, so with
 * V_c = 0 and zero added mass this is the thesis model (3.8)-(3.9) itself.
 *
 * Jets: throttle -> RPM (3.11) with the rate limit (3.12); nozzle demand -> angle (3.15) with the
 * rate limit (3.16); thrust (3.13)-(3.14) from the water-relative surge in knots; forces (3.17)-(3.18).
 * Sign convention: delta > 0 gives tau_v > 0 and, with l_x < 0, tau_r = l_x tau_v < 0 (port turn).
 *
 * Integration: the actuators move once per internal step (discrete 3.12/3.16, the rate scaled by the
 * step), then the hull state takes one classical Runge-Kutta 4 step with the actuators held. A
 * communication step h is n whole internal steps plus one partial step of the remainder.
 *
 * The same model splits in two for a plant of two FMUs (m->part, fmus/models.py): the hull (PART_HULL)
 * integrates (3.8)-(3.9) under forces it is given, held over each of its steps; the jets (PART_JETS) move
 * their actuators (3.11)-(3.16) and give the forces (3.13)-(3.18) for the surge speed they are given. The
 * forces depend on the surge speed and the motion on the forces: a loop the co-simulation master breaks,
 * with a lag of one of its steps (Jacobi), which the whole vessel, integrating both together, does not have.
 */
#include "model.h"

#include <math.h>
#include <stdio.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif
#ifndef M_PI_2
#define M_PI_2 1.57079632679489661923
#endif

#define KNOTS_PER_MPS (3600.0 / 1852.0)

static double clamp(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

static double wrap_pi(double a) {
    /* to (-pi, pi] */
    double w = fmod(a + M_PI, 2.0 * M_PI);
    if (w <= 0.0) w += 2.0 * M_PI;
    return w - M_PI;
}

/* One jet's thrust, eqs. 3.13-3.14, from the water-relative surge speed; never negative. */
static double jet_thrust(const ModelData *m, double rpm, double u_r) {
    double u_kn = u_r * KNOTS_PER_MPS;
    double alpha = m->b0 + m->b1 * rpm + m->b2 * rpm * rpm;
    double t = 0.5 * alpha * (m->a0 + m->a1 * u_kn + m->a2 * u_kn * u_kn);
    return t > 0.0 ? t : 0.0;
}

/* Rate-limited move of x towards target by at most rate*dt, eqs. 3.12 and 3.16. */
static double rate_limit(double x, double target, double rate, double dt) {
    double dmax = rate * dt;
    double d = target - x;
    if (fabs(d) > dmax) return x + (d > 0.0 ? dmax : -dmax);
    return target;
}

typedef struct { double n, e, psi, u, v, r; } HullState;
typedef struct { double u, v, r; } Forces;

/* Both jets' forces on the hull for the actuator state (rpm, delta) at the surge speed u_r, eqs. 3.17-3.18. */
static Forces jet_forces(const ModelData *m, double rpm, double delta, double u_r) {
    const double T = jet_thrust(m, rpm, u_r);
    Forces f;
    f.u = 2.0 * T * cos(delta);                                /* (3.17a) */
    f.v = 2.0 * T * sin(delta);                                /* (3.17b) */
    f.r = m->l_x * f.v;                                        /* (3.18)  */
    return f;
}

/* Time derivative of the hull state, eqs. 3.8-3.9, under `held` forces (the hull alone) or, when NULL, the
 * jets' forces at this state's surge speed for the fixed actuator state (rpm, delta) (the whole vessel). */
static HullState hull_derivative(const ModelData *m, const HullState *s, double rpm, double delta,
                                 const Forces *held) {
    HullState d;
    const double u = s->u, v = s->v, r = s->r;
    const Forces f = held ? *held : jet_forces(m, rpm, delta, u);
    const double tau_u = f.u, tau_v = f.v, tau_r = f.r;
    /* -D(nu) nu, the damping terms of (3.9) */
    const double damp_u = m->X_u * u + m->X_uu * fabs(u) * u + m->X_uuu * u * u * u;
    const double damp_v = m->Y_v * v + m->Y_r * r + m->Y_vv * fabs(v) * v + m->Y_vvv * v * v * v;
    const double damp_r = m->N_v * v + m->N_r * r + m->N_rr * fabs(r) * r + m->N_rrr * r * r * r;
    /* -C_RB(nu) nu = [m v r, -m u r, 0], -C_A(nu) nu = [-Y_vdot v r, X_udot u r, -(X_udot - Y_vdot) u v] */
    d.u = (tau_u + m->mass * v * r - m->Y_vdot * v * r + damp_u) / (m->mass - m->X_udot);
    d.v = (tau_v - m->mass * u * r + m->X_udot * u * r + damp_v) / (m->mass - m->Y_vdot);
    d.r = (tau_r - (m->X_udot - m->Y_vdot) * u * v + damp_r) / (m->inertia_z - m->N_rdot);
    const double c = cos(s->psi), sn = sin(s->psi);
    d.n = u * c - v * sn + m->current_speed * cos(m->current_direction);   /* (3.8a) */
    d.e = u * sn + v * c + m->current_speed * sin(m->current_direction);   /* (3.8b) */
    d.psi = r;                                                              /* (3.8c) */
    return d;
}

static HullState axpy(const HullState *x, double a, const HullState *y) {
    HullState z = {x->n + a * y->n, x->e + a * y->e, x->psi + a * y->psi,
                   x->u + a * y->u, x->v + a * y->v, x->r + a * y->r};
    return z;
}

static void internal_step(ModelData *m, double dt) {
    if (m->part != PART_HULL) {
        const double rpm_d = m->rpm_min + clamp(m->throttle, 0.0, 1.0) * (m->rpm_max - m->rpm_min);  /* (3.11) */
        const double delta_d = -m->nozzle_max + clamp(m->nozzle, 0.0, 1.0) * 2.0 * m->nozzle_max;    /* (3.15) */
        m->rpm = rate_limit(m->rpm, rpm_d, m->rpm_rate, dt);          /* (3.12) */
        m->delta = rate_limit(m->delta, delta_d, m->nozzle_rate, dt); /* (3.16) */
    }
    if (m->part == PART_JETS) return;

    const Forces given = {m->tau_u_in, m->tau_v_in, m->tau_r_in};
    const Forces *held = m->part == PART_HULL ? &given : NULL;
    HullState s = {m->north, m->east, m->psi, m->u_r, m->v_r, m->r};
    HullState k1 = hull_derivative(m, &s, m->rpm, m->delta, held);
    HullState s2 = axpy(&s, 0.5 * dt, &k1);
    HullState k2 = hull_derivative(m, &s2, m->rpm, m->delta, held);
    HullState s3 = axpy(&s, 0.5 * dt, &k2);
    HullState k3 = hull_derivative(m, &s3, m->rpm, m->delta, held);
    HullState s4 = axpy(&s, dt, &k3);
    HullState k4 = hull_derivative(m, &s4, m->rpm, m->delta, held);
    m->north += dt / 6.0 * (k1.n + 2.0 * k2.n + 2.0 * k3.n + k4.n);
    m->east += dt / 6.0 * (k1.e + 2.0 * k2.e + 2.0 * k3.e + k4.e);
    m->psi += dt / 6.0 * (k1.psi + 2.0 * k2.psi + 2.0 * k3.psi + k4.psi);
    m->u_r += dt / 6.0 * (k1.u + 2.0 * k2.u + 2.0 * k3.u + k4.u);
    m->v_r += dt / 6.0 * (k1.v + 2.0 * k2.v + 2.0 * k3.v + k4.v);
    m->r += dt / 6.0 * (k1.r + 2.0 * k2.r + 2.0 * k3.r + k4.r);
}

/* The jets' outputs for their actuator state at the surge speed u_r. */
static void jet_outputs(ModelData *m, double u_r) {
    m->thrust = jet_thrust(m, m->rpm, u_r);
    m->tau_u = 2.0 * m->thrust * cos(m->delta);
    m->tau_v = 2.0 * m->thrust * sin(m->delta);
    m->tau_r = m->l_x * m->tau_v;
}

void model_outputs(ModelData *m) {
    if (m->part == PART_JETS) {
        jet_outputs(m, m->surge_in);
        return;
    }
    const double c = cos(m->psi), s = sin(m->psi);
    const double vc_n = m->current_speed * cos(m->current_direction);
    const double vc_e = m->current_speed * sin(m->current_direction);
    m->heading = wrap_pi(m->psi);
    /* over-ground body velocity nu = nu_r + R(psi)^T v_c */
    m->surge = m->u_r + c * vc_n + s * vc_e;
    m->sway = m->v_r - s * vc_n + c * vc_e;
    m->yaw_rate = m->r;
    if (m->part == PART_WHOLE) jet_outputs(m, m->u_r);
}

void model_inputs_set(ModelData *m) {
    if (m->part == PART_JETS) jet_outputs(m, m->surge_in);
}

#define CHECK(cond, ...) do { if (!(cond)) { snprintf(msg, msg_len, __VA_ARGS__); return -1; } } while (0)

int model_start(ModelData *m, char *msg, size_t msg_len) {
    CHECK(m->internal_step > 0.0 && m->internal_step <= 0.01,
          "parameter internal_step must be in (0, 0.01] s (got %g)", m->internal_step);
    if (m->part != PART_JETS) {
        CHECK(m->mass > 0.0, "parameter m must be > 0 (got %g)", m->mass);
        CHECK(m->inertia_z > 0.0, "parameter I_z must be > 0 (got %g)", m->inertia_z);
        CHECK(m->mass - m->X_udot > 0.0 && m->mass - m->Y_vdot > 0.0 && m->inertia_z - m->N_rdot > 0.0,
              "added mass makes the inertia matrix singular (X_udot=%g Y_vdot=%g N_rdot=%g)",
              m->X_udot, m->Y_vdot, m->N_rdot);
        CHECK(m->current_speed >= 0.0, "current_speed must be >= 0 (got %g)", m->current_speed);
    }
    if (m->part != PART_HULL) {
        CHECK(m->rpm_max > m->rpm_min && m->rpm_min >= 0.0, "need 0 <= rpm_min < rpm_max (got %g, %g)",
              m->rpm_min, m->rpm_max);
        CHECK(m->rpm_rate > 0.0 && m->nozzle_rate > 0.0, "rate limits rpm_rate and nozzle_rate must be > 0");
        CHECK(m->nozzle_max > 0.0 && m->nozzle_max < M_PI_2, "nozzle_max must be in (0, pi/2) rad");
    }
    const double c = cos(m->heading_0), s = sin(m->heading_0);
    const double vc_n = m->current_speed * cos(m->current_direction);
    const double vc_e = m->current_speed * sin(m->current_direction);
    m->north = m->north_0;
    m->east = m->east_0;
    m->psi = m->heading_0;
    m->u_r = m->surge_0 - (c * vc_n + s * vc_e);
    m->v_r = m->sway_0 - (-s * vc_n + c * vc_e);
    m->r = m->yaw_rate_0;
    m->rpm = clamp(m->rpm_0, m->rpm_min, m->rpm_max);
    m->delta = clamp(m->nozzle_angle_0, -m->nozzle_max, m->nozzle_max);
    model_outputs(m);
    return 0;
}

int model_advance(ModelData *m, double h, char *msg, size_t msg_len) {
    CHECK(isfinite(h) && h > 0.0, "communication step size must be > 0 (got %g)", h);
    const double dt = m->internal_step;
    /* whole internal steps; the tolerance keeps 0.1/0.01 from becoming 9 steps + a sliver */
    long n = (long)floor(h / dt + 1e-9);
    double rest = h - (double)n * dt;
    for (long i = 0; i < n; i++) internal_step(m, dt);
    if (rest > 1e-12 * dt) internal_step(m, rest);
    m->time += h;
    model_outputs(m);
    CHECK(isfinite(m->north) && isfinite(m->east) && isfinite(m->psi) && isfinite(m->u_r) &&
          isfinite(m->v_r) && isfinite(m->r) && isfinite(m->tau_u), "state became non-finite at t=%g", m->time);
    return 0;
}
