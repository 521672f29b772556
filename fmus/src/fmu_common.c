/* Standard-independent FMU plumbing. The variable table, start values and the instantiation token
 * come from the generated config.h (fmus/build.py), so they always match modelDescription.xml. */
#include "fmu_common.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "config.h"

const char *const COMMON_TOKEN = INSTANTIATION_TOKEN;

void common_log(Instance *inst, CommonStatus status, const char *category, const char *fmt, ...) {
    if (!inst || !inst->log) return;
    if (!inst->logging_on && status == ST_OK) return;
    char buf[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    inst->log(inst, status, category, buf);
}

static CommonStatus fail(Instance *inst, const char *fmt, const char *detail) {
    common_log(inst, ST_ERROR, "logStatusError", fmt, detail);
    return ST_ERROR;
}

void common_reset(Instance *inst) {
    memset(&inst->data, 0, sizeof inst->data);
    set_start_values(&inst->data);
    inst->phase = PHASE_INSTANTIATED;
}

Instance *common_instantiate(const char *name, const char *token, LogFn log, void *env,
                             void *callbacks, int logging_on) {
    Instance *inst = (Instance *)calloc(1, sizeof(Instance));
    if (!inst) return NULL;
    inst->log = log;
    inst->env = env;
    inst->callbacks = callbacks;
    inst->logging_on = logging_on;
    snprintf(inst->name, sizeof inst->name, "%s", name ? name : "instance");
    if (token && strcmp(token, INSTANTIATION_TOKEN) != 0) {
        common_log(inst, ST_ERROR, "logStatusError", "instantiation token %s does not match %s",
                   token, INSTANTIATION_TOKEN);
        free(inst);
        return NULL;
    }
    common_reset(inst);
    return inst;
}

void common_free(Instance *inst) { free(inst); }

static const VarInfo *lookup(unsigned int vr) {
    if (vr < 1 || vr > N_VARIABLES) return NULL;
    return &VARIABLES[vr - 1];
}

static double *slot(Instance *inst, const VarInfo *v) { return (double *)((char *)&inst->data + v->offset); }

/* The FMU's value of a variable from the model's, and back (the identity unless the variable is declared in
 * other units than the model computes in). */
static double to_fmu(const VarInfo *v, double x) { return v->converted ? v->scale * x + v->offset_value : x; }
static double from_fmu(const VarInfo *v, double x) { return v->converted ? (x - v->offset_value) / v->scale : x; }

CommonStatus common_enter_init(Instance *inst, double start_time) {
    if (inst->phase != PHASE_INSTANTIATED) return fail(inst, "%s", "enterInitializationMode called twice or after initialization");
    inst->data.time = start_time;
    inst->phase = PHASE_INITIALIZATION;
    return ST_OK;
}

CommonStatus common_exit_init(Instance *inst) {
    char msg[256] = "";
    if (inst->phase != PHASE_INITIALIZATION) return fail(inst, "%s", "exitInitializationMode outside initialization mode");
    if (model_start(&inst->data, msg, sizeof msg) != 0) {
        inst->phase = PHASE_ERROR;
        return fail(inst, "%s", msg);
    }
    inst->phase = PHASE_STEP;
    return ST_OK;
}

CommonStatus common_get(Instance *inst, const unsigned int vr[], size_t n, double value[]) {
    char msg[256] = "";
    if (inst->phase == PHASE_INITIALIZATION || inst->phase == PHASE_INSTANTIATED) {
        /* outputs as they will be at the start time: initialise a scratch copy */
        ModelData scratch = inst->data;
        if (model_start(&scratch, msg, sizeof msg) == 0) {
            for (size_t i = 0; i < n; i++) {
                const VarInfo *v = lookup(vr[i]);
                if (!v) {
                    common_log(inst, ST_ERROR, "logStatusError", "unknown value reference %u", vr[i]);
                    return ST_ERROR;
                }
                value[i] = to_fmu(v, *(double *)((char *)&scratch + v->offset));
            }
            return ST_OK;
        }
    }
    for (size_t i = 0; i < n; i++) {
        const VarInfo *v = lookup(vr[i]);
        if (!v) {
            common_log(inst, ST_ERROR, "logStatusError", "unknown value reference %u", vr[i]);
            return ST_ERROR;
        }
        value[i] = to_fmu(v, *slot(inst, v));
    }
    return ST_OK;
}

CommonStatus common_set(Instance *inst, const unsigned int vr[], size_t n, const double value[]) {
    for (size_t i = 0; i < n; i++) {
        const VarInfo *v = lookup(vr[i]);
        if (!v) {
            common_log(inst, ST_ERROR, "logStatusError", "unknown value reference %u", vr[i]);
            return ST_ERROR;
        }
        if (v->causality == CAUS_OUTPUT) {
            common_log(inst, ST_ERROR, "logStatusError", "variable %s is an output and cannot be set", v->name);
            return ST_ERROR;
        }
        if (v->causality == CAUS_PARAMETER && inst->phase != PHASE_INSTANTIATED &&
            inst->phase != PHASE_INITIALIZATION) {
            common_log(inst, ST_ERROR, "logStatusError",
                       "parameter %s is fixed and can only be set before initialization ends", v->name);
            return ST_ERROR;
        }
        if (!isfinite(value[i])) {
            common_log(inst, ST_ERROR, "logStatusError", "non-finite value %g for %s rejected", value[i], v->name);
            return ST_ERROR;
        }
    }
    int inputs = 0;
    for (size_t i = 0; i < n; i++) {
        const VarInfo *v = lookup(vr[i]);
        *slot(inst, v) = from_fmu(v, value[i]);
        inputs |= v->causality == CAUS_INPUT;
    }
    if (inputs && inst->phase == PHASE_STEP) model_inputs_set(&inst->data);
    return ST_OK;
}

CommonStatus common_do_step(Instance *inst, double current_time, double h) {
    char msg[256] = "";
    if (inst->phase != PHASE_STEP) return fail(inst, "%s", "doStep called outside step mode");
    if (!(h > 0.0) || !isfinite(h)) {
        common_log(inst, ST_ERROR, "logStatusError", "communication step size must be > 0 (got %g)", h);
        return ST_ERROR;
    }
    if (fabs(current_time - inst->data.time) > 1e-9 * (1.0 + fabs(current_time))) {
        common_log(inst, ST_WARNING, "logStatusWarning",
                   "currentCommunicationPoint %.17g differs from the model time %.17g", current_time,
                   inst->data.time);
    }
    if (model_advance(&inst->data, h, msg, sizeof msg) != 0) {
        inst->phase = PHASE_ERROR;
        return fail(inst, "%s", msg);
    }
    inst->data.time = current_time + h;
    return ST_OK;
}

CommonStatus common_terminate(Instance *inst) {
    inst->phase = PHASE_TERMINATED;
    return ST_OK;
}

CommonStatus common_state_get(Instance *inst, void **state) {
    Instance *copy = (Instance *)malloc(sizeof(Instance));
    if (!copy) return fail(inst, "%s", "out of memory for an FMU state");
    free(*state);
    memcpy(copy, inst, sizeof(Instance));
    *state = copy;
    return ST_OK;
}

CommonStatus common_state_set(Instance *inst, const void *state) {
    const Instance *s = (const Instance *)state;
    if (!s) return fail(inst, "%s", "no FMU state to set");
    inst->data = s->data;
    inst->phase = s->phase;
    return ST_OK;
}

void common_state_free(void **state) {
    if (state && *state) {
        free(*state);
        *state = NULL;
    }
}

size_t common_state_size(void) { return sizeof(ModelData) + sizeof(Phase); }

CommonStatus common_state_serialize(Instance *inst, const void *state, unsigned char *bytes, size_t size) {
    const Instance *s = (const Instance *)state;
    if (!s) return fail(inst, "%s", "no FMU state to serialize");
    if (size < common_state_size()) return fail(inst, "%s", "buffer too short for the serialized FMU state");
    memcpy(bytes, &s->data, sizeof(ModelData));
    memcpy(bytes + sizeof(ModelData), &s->phase, sizeof(Phase));
    return ST_OK;
}

CommonStatus common_state_deserialize(Instance *inst, const unsigned char *bytes, size_t size, void **state) {
    if (size < common_state_size()) return fail(inst, "%s", "serialized FMU state too short");
    Instance *copy = (Instance *)malloc(sizeof(Instance));
    if (!copy) return fail(inst, "%s", "out of memory for an FMU state");
    memcpy(copy, inst, sizeof(Instance));
    memcpy(&copy->data, bytes, sizeof(ModelData));
    memcpy(&copy->phase, bytes + sizeof(ModelData), sizeof(Phase));
    free(*state);
    *state = copy;
    return ST_OK;
}
