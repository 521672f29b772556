/* Standard-independent FMU plumbing shared by fmi2_glue.c and fmi3_glue.c: the instance, its
 * phase, variable access by value reference with the checks FMI asks for, logging. */
#ifndef USV_FMU_COMMON_H
#define USV_FMU_COMMON_H

#include <stddef.h>

#include "model.h"

typedef enum { CAUS_PARAMETER, CAUS_INPUT, CAUS_OUTPUT } Causality;

typedef struct {
    unsigned int vr;
    size_t offset;
    Causality causality;
    const char *name;
    int converted;        /* the FMU's value is scale * the model's + offset (a variable in other units) */
    double scale, offset_value;
} VarInfo;

typedef enum { PHASE_INSTANTIATED, PHASE_INITIALIZATION, PHASE_STEP, PHASE_TERMINATED, PHASE_ERROR } Phase;

typedef enum { ST_OK = 0, ST_WARNING = 1, ST_ERROR = 3 } CommonStatus;

struct Instance;
typedef void (*LogFn)(struct Instance *inst, CommonStatus status, const char *category, const char *msg);

typedef struct Instance {
    ModelData data;
    Phase phase;
    int logging_on;
    char name[128];
    LogFn log;
    void *env;       /* the importer's callbacks / environment */
    void *callbacks; /* FMI 2 callback struct (NULL for FMI 3) */
} Instance;

Instance *common_instantiate(const char *name, const char *token, LogFn log, void *env,
                             void *callbacks, int logging_on);
void common_free(Instance *inst);
void common_reset(Instance *inst);
void common_log(Instance *inst, CommonStatus status, const char *category, const char *fmt, ...);

CommonStatus common_enter_init(Instance *inst, double start_time);
CommonStatus common_exit_init(Instance *inst);
CommonStatus common_get(Instance *inst, const unsigned int vr[], size_t n, double value[]);
CommonStatus common_set(Instance *inst, const unsigned int vr[], size_t n, const double value[]);
CommonStatus common_do_step(Instance *inst, double current_time, double h);
CommonStatus common_terminate(Instance *inst);

/* FMU state (get / set / free / serialize, FMI 2.0 and 3.0 alike): the model is a plain struct, so a
 * snapshot is a copy of the instance, and its serialized form the model data and the phase. */
CommonStatus common_state_get(Instance *inst, void **state);
CommonStatus common_state_set(Instance *inst, const void *state);
void common_state_free(void **state);
size_t common_state_size(void);
CommonStatus common_state_serialize(Instance *inst, const void *state, unsigned char *bytes, size_t size);
CommonStatus common_state_deserialize(Instance *inst, const unsigned char *bytes, size_t size, void **state);

extern const char *const COMMON_TOKEN;

#endif
