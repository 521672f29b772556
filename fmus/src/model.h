/* Odin/Frigg plant model: Fossen 3-DOF hull with linked twin water jets (thesis ch. 3).
 *
 * The model knows nothing of FMI. The glue (fmi2_glue.c, fmi3_glue.c, fmu_common.c) reaches its
 * variables through the generated table in config.h (value reference -> offset in ModelData).
 */
#ifndef USV_MODEL_H
#define USV_MODEL_H

#include <stddef.h>

/* Which part of the plant an FMU is (set by the generated config.h, fmus/models.py): the whole vessel, or
 * one of the two FMUs it splits into for a co-simulation of its own (the built-in SSP) - the hull (forces
 * in, motion out) or the water jets (demands and the surge speed in, forces out). */
enum { PART_WHOLE = 0, PART_HULL = 1, PART_JETS = 2 };

typedef struct {
    int part;
    /* hull, eqs. 3.3-3.9, Fossen sign convention (damping derivatives <= 0) */
    double mass, inertia_z;
    double X_u, Y_v, Y_r, N_v, N_r;
    double X_uu, Y_vv, N_rr;          /* X_{|u|u}, Y_{|v|v}, N_{|r|r} */
    double X_uuu, Y_vvv, N_rrr;
    double X_udot, Y_vdot, N_rdot;    /* added mass, eq. 3.3b (0 in the base plant) */
    /* linked water jets, eqs. 3.11-3.19 */
    double l_x, l_y;
    double a0, a1, a2, b0, b1, b2;
    double rpm_min, rpm_max, rpm_rate;
    double nozzle_max, nozzle_rate;
    /* environment: constant irrotational current in NED (0 in the base plant) */
    double current_speed, current_direction;
    /* solver */
    double internal_step;
    /* initial state */
    double north_0, east_0, heading_0, surge_0, sway_0, yaw_rate_0, rpm_0, nozzle_angle_0;
    /* inputs */
    double throttle, nozzle;
    double tau_u_in, tau_v_in, tau_r_in; /* the hull's: the jets' forces, held over a step */
    double surge_in;                     /* the jets': the surge speed through the water, held over a step */
    /* continuous state: eta = [north, east, psi], water-relative nu_r = [u_r, v_r, r] */
    double north, east, psi, u_r, v_r, r;
    /* discrete actuator state after the rate limits (3.12), (3.16) */
    double rpm, delta;
    /* outputs */
    double heading, surge, sway, yaw_rate, thrust, tau_u, tau_v, tau_r;
    double time;
} ModelData;

/* Check parameters and set the state from the *_0 parameters. Returns 0, or -1 with msg filled. */
int model_start(ModelData *m, char *msg, size_t msg_len);

/* Advance by h > 0 seconds: whole internal steps, then one partial step for the remainder. */
int model_advance(ModelData *m, double h, char *msg, size_t msg_len);

/* Recompute all outputs from the state (called after start and after every step). */
void model_outputs(ModelData *m);

/* The inputs were set: recompute the outputs that depend on them directly (the jets' forces on the surge
 * speed; no output of the whole vessel or of the hull does). */
void model_inputs_set(ModelData *m);

#endif
