/* FMI 1.0 Co-Simulation (stand-alone) entry points: a thin translation onto fmu_common.c.
 *
 * FMI 1.0 prefixes every function with the model identifier (MODEL_IDENTIFIER, given by the build on the
 * command line) and passes the callbacks by value; a slave is instantiated, its parameters set, then
 * fmiInitializeSlave runs initialization in one call. Many FMUs of the maritime ecosystem are FMI 1.0. */
#include <stdlib.h>

#include "fmi1Functions.h"
#include "fmu_common.h"

#define CONCAT_(a, b) a##_##b
#define CONCAT(a, b) CONCAT_(a, b)
#define FN(name) CONCAT(MODEL_IDENTIFIER, name)

#define INST ((Instance *)c)
#define STATUS(s) ((s) == ST_OK ? fmi1OK : ((s) == ST_WARNING ? fmi1Warning : fmi1Error))
#define UNSUPPORTED(fn)                                                                      \
    do {                                                                                     \
        common_log(INST, ST_ERROR, "logStatusError", "%s is not supported by this FMU", fn); \
        return fmi1Error;                                                                    \
    } while (0)

/* The message goes as the format itself, its '%' doubled: an importer that does not format FMI 1.0's
 * variadic message (fmpy's Python logger) still reads it whole. */
static void log_fmi1(Instance *inst, CommonStatus status, const char *category, const char *msg) {
    const fmi1CallbackFunctions *cb = (const fmi1CallbackFunctions *)inst->callbacks;
    char escaped[1024];
    size_t j = 0;
    for (size_t i = 0; msg[i] && j + 2 < sizeof escaped; i++) {
        if (msg[i] == '%') escaped[j++] = '%';
        escaped[j++] = msg[i];
    }
    escaped[j] = '\0';
    if (cb && cb->logger) cb->logger(inst, inst->name, STATUS(status), category, escaped);
}

const char *FN(fmiGetTypesPlatform)(void) { return "standard32"; }
const char *FN(fmiGetVersion)(void) { return "1.0"; }

fmi1Status FN(fmiSetDebugLogging)(fmi1Component c, fmi1Boolean loggingOn) {
    INST->logging_on = loggingOn;
    return fmi1OK;
}

fmi1Component FN(fmiInstantiateSlave)(fmi1String instanceName, fmi1String fmuGUID, fmi1String fmuLocation,
                                      fmi1String mimeType, fmi1Real timeout, fmi1Boolean visible,
                                      fmi1Boolean interactive, fmi1CallbackFunctions functions,
                                      fmi1Boolean loggingOn) {
    (void)fmuLocation; (void)mimeType; (void)timeout; (void)visible; (void)interactive;
    fmi1CallbackFunctions *cb = (fmi1CallbackFunctions *)calloc(1, sizeof(fmi1CallbackFunctions));
    if (!cb) return NULL;
    *cb = functions;
    Instance *inst = common_instantiate(instanceName, fmuGUID, log_fmi1, NULL, cb, loggingOn);
    if (!inst) {
        if (functions.logger)
            functions.logger(NULL, instanceName, fmi1Error, "logStatusError",
                             "instantiation failed (GUID %s does not match %s?)", fmuGUID, COMMON_TOKEN);
        free(cb);
    }
    return inst;
}

fmi1Status FN(fmiInitializeSlave)(fmi1Component c, fmi1Real tStart, fmi1Boolean StopTimeDefined, fmi1Real tStop) {
    (void)StopTimeDefined; (void)tStop;
    CommonStatus s = common_enter_init(INST, tStart);
    if (s != ST_OK) return STATUS(s);
    return STATUS(common_exit_init(INST));
}

fmi1Status FN(fmiTerminateSlave)(fmi1Component c) { return STATUS(common_terminate(INST)); }

fmi1Status FN(fmiResetSlave)(fmi1Component c) {
    common_reset(INST);
    return fmi1OK;
}

void FN(fmiFreeSlaveInstance)(fmi1Component c) {
    if (!c) return;
    free(INST->callbacks);
    common_free(INST);
}

fmi1Status FN(fmiGetReal)(fmi1Component c, const fmi1ValueReference vr[], size_t nvr, fmi1Real value[]) {
    return STATUS(common_get(INST, vr, nvr, value));
}
fmi1Status FN(fmiSetReal)(fmi1Component c, const fmi1ValueReference vr[], size_t nvr, const fmi1Real value[]) {
    return STATUS(common_set(INST, vr, nvr, value));
}

fmi1Status FN(fmiGetInteger)(fmi1Component c, const fmi1ValueReference vr[], size_t nvr, fmi1Integer value[]) {
    (void)vr; (void)value;
    if (nvr == 0) return fmi1OK;
    UNSUPPORTED("fmiGetInteger (no Integer variables)");
}
fmi1Status FN(fmiGetBoolean)(fmi1Component c, const fmi1ValueReference vr[], size_t nvr, fmi1Boolean value[]) {
    (void)vr; (void)value;
    if (nvr == 0) return fmi1OK;
    UNSUPPORTED("fmiGetBoolean (no Boolean variables)");
}
fmi1Status FN(fmiGetString)(fmi1Component c, const fmi1ValueReference vr[], size_t nvr, fmi1String value[]) {
    (void)vr; (void)value;
    if (nvr == 0) return fmi1OK;
    UNSUPPORTED("fmiGetString (no String variables)");
}
fmi1Status FN(fmiSetInteger)(fmi1Component c, const fmi1ValueReference vr[], size_t nvr, const fmi1Integer value[]) {
    (void)vr; (void)value;
    if (nvr == 0) return fmi1OK;
    UNSUPPORTED("fmiSetInteger (no Integer variables)");
}
fmi1Status FN(fmiSetBoolean)(fmi1Component c, const fmi1ValueReference vr[], size_t nvr, const fmi1Boolean value[]) {
    (void)vr; (void)value;
    if (nvr == 0) return fmi1OK;
    UNSUPPORTED("fmiSetBoolean (no Boolean variables)");
}
fmi1Status FN(fmiSetString)(fmi1Component c, const fmi1ValueReference vr[], size_t nvr, const fmi1String value[]) {
    (void)vr; (void)value;
    if (nvr == 0) return fmi1OK;
    UNSUPPORTED("fmiSetString (no String variables)");
}

fmi1Status FN(fmiSetRealInputDerivatives)(fmi1Component c, const fmi1ValueReference vr[], size_t nvr,
                                          const fmi1Integer order[], const fmi1Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    UNSUPPORTED("fmiSetRealInputDerivatives");
}
fmi1Status FN(fmiGetRealOutputDerivatives)(fmi1Component c, const fmi1ValueReference vr[], size_t nvr,
                                           const fmi1Integer order[], fmi1Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    UNSUPPORTED("fmiGetRealOutputDerivatives");
}

fmi1Status FN(fmiDoStep)(fmi1Component c, fmi1Real currentCommunicationPoint, fmi1Real communicationStepSize,
                         fmi1Boolean newStep) {
    (void)newStep;
    return STATUS(common_do_step(INST, currentCommunicationPoint, communicationStepSize));
}
fmi1Status FN(fmiCancelStep)(fmi1Component c) { UNSUPPORTED("fmiCancelStep"); }

fmi1Status FN(fmiGetStatus)(fmi1Component c, const fmi1StatusKind s, fmi1Status *value) {
    (void)s; (void)value;
    UNSUPPORTED("fmiGetStatus (doStep is never asynchronous)");
}
fmi1Status FN(fmiGetRealStatus)(fmi1Component c, const fmi1StatusKind s, fmi1Real *value) {
    if (s == fmi1LastSuccessfulTime) {
        *value = INST->data.time;
        return fmi1OK;
    }
    UNSUPPORTED("fmiGetRealStatus for this status kind");
}
fmi1Status FN(fmiGetIntegerStatus)(fmi1Component c, const fmi1StatusKind s, fmi1Integer *value) {
    (void)s; (void)value;
    UNSUPPORTED("fmiGetIntegerStatus");
}
fmi1Status FN(fmiGetBooleanStatus)(fmi1Component c, const fmi1StatusKind s, fmi1Boolean *value) {
    (void)s; (void)value;
    UNSUPPORTED("fmiGetBooleanStatus");
}
fmi1Status FN(fmiGetStringStatus)(fmi1Component c, const fmi1StatusKind s, fmi1String *value) {
    (void)s; (void)value;
    UNSUPPORTED("fmiGetStringStatus");
}
