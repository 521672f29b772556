/* A vessel that brings its own low-level control (a test plant for plant.interface = "reference"): it takes a
 * speed and a heading reference and tracks them with a first-order speed response and a saturated heading
 * loop over a first-order yaw-rate response (a Nomoto-like model, no sway). Built by the tests with
 * usvcosim's FMI glue (fmus.build, PlantModel.sources). */
#ifndef KINEMATIC_MODEL_H
#define KINEMATIC_MODEL_H

#include <stddef.h>

enum { PART_WHOLE = 0, PART_HULL = 1, PART_JETS = 2 };

typedef struct {
    int part;
    double t_speed, t_yaw, k_heading, yaw_rate_max, internal_step;  /* parameters */
    double x_0, y_0, psi_0, u_0, v_0, r_0;                            /* initial state */
    double speed_ref, heading_ref;                                    /* inputs */
    double x, y, psi, u, r;                                           /* state */
    double heading, sway;                                             /* outputs besides the state */
    double time;
} ModelData;

int model_start(ModelData *m, char *msg, size_t msg_len);
int model_advance(ModelData *m, double h, char *msg, size_t msg_len);
void model_outputs(ModelData *m);
void model_inputs_set(ModelData *m);

#endif
