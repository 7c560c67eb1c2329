/* FMI 2.0 co-simulation glue: maps the FMI 2 API onto core.c. Model independent.
 * Model exchange is not offered; its functions exist (importers resolve every symbol) and report an error. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model.h"

#define COMP ((ModelInstance *)c)

static void log_fmi2(const ModelInstance *comp, Status status, const char *category, const char *message) {
    const fmi2CallbackFunctions *functions = comp->environment;
    if (functions->logger)
        functions->logger(functions->componentEnvironment, comp->instance_name, (fmi2Status)status, category, "%s",
                          message);
}

static fmi2Status unsupported(fmi2Component c, const char *function) {
    core_log(COMP, STATUS_ERROR, "logStatusError", "%s is not supported by this FMU", function);
    return fmi2Error;
}

/* The native path of a file: URI (fmuResourceLocation), percent-decoded; NULL if it is none. */
static char *path_of_file_uri(const char *uri) {
    if (!uri || strncmp(uri, "file:", 5) != 0) return NULL;
    const char *p = uri + 5;
    if (strncmp(p, "//localhost/", 12) == 0) p += 11;
    else if (strncmp(p, "///", 3) == 0) p += 2;
#ifdef _WIN32
    if (p[0] == '/' && p[1] && p[2] == ':') p++; /* file:///C:/... */
#endif
    char *path = malloc(strlen(p) + 1);
    if (!path) return NULL;
    char *out = path;
    for (; *p; p++) {
        unsigned int byte;
        if (p[0] == '%' && p[1] && p[2] && sscanf(p + 1, "%2x", &byte) == 1) {
            *out++ = (char)byte;
            p += 2;
        } else {
            *out++ = *p;
        }
    }
    *out = '\0';
    return path;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)nCategories; (void)categories;
    if (!c) return fmi2Error;
    COMP->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)visible;
    if (!functions) return NULL;
    const char *problem = NULL;
    if (fmuType != fmi2CoSimulation) problem = "only co-simulation is supported";
    else if (!fmuGUID || strcmp(fmuGUID, INSTANTIATION_TOKEN) != 0)
        problem = "GUID does not match this binary (" INSTANTIATION_TOKEN ")";
    if (problem) {
        if (functions->logger) functions->logger(functions->componentEnvironment, instanceName, fmi2Error,
                                                 "logStatusError", "%s", problem);
        return NULL;
    }
    /* the importer keeps the callbacks alive for the instance's life; copy them all the same */
    fmi2CallbackFunctions *copy = malloc(sizeof *copy);
    if (!copy) return NULL;
    memcpy(copy, functions, sizeof *copy);
    char *resource_dir = path_of_file_uri(fmuResourceLocation);
    ModelInstance *comp = core_instantiate(instanceName, resource_dir, log_fmi2, copy, loggingOn);
    free(resource_dir);
    if (!comp) free(copy);
    return comp;
}

void fmi2FreeInstance(fmi2Component c) {
    if (!c) return;
    free(COMP->environment);
    core_free(COMP);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (!core_allowed(COMP, "fmi2SetupExperiment", IN(MODE_INSTANTIATED))) return fmi2Error;
    COMP->data.value[VR_time] = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    if (!core_allowed(COMP, "fmi2EnterInitializationMode", IN(MODE_INSTANTIATED))) return fmi2Error;
    return (fmi2Status)core_enter_initialization(COMP, COMP->data.value[VR_time]);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    if (!core_allowed(COMP, "fmi2ExitInitializationMode", IN(MODE_INITIALIZATION))) return fmi2Error;
    return (fmi2Status)core_exit_initialization(COMP);
}

fmi2Status fmi2Terminate(fmi2Component c) {
    if (!core_allowed(COMP, "fmi2Terminate", IN(MODE_STEP))) return fmi2Error;
    COMP->data.mode = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    if (!c) return fmi2Error;
    core_reset(COMP);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    if (!core_allowed(COMP, "fmi2GetReal", ANY_MODE)) return fmi2Error;
    return (fmi2Status)core_get(COMP, TYPE_FLOAT64, vr, nvr, value);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    if (!core_allowed(COMP, "fmi2SetReal", ANY_MODE)) return fmi2Error;
    return (fmi2Status)core_set(COMP, TYPE_FLOAT64, vr, nvr, value);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    if (!core_allowed(COMP, "fmi2GetBoolean", ANY_MODE)) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        double v;
        if (core_get(COMP, TYPE_BOOLEAN, &vr[i], 1, &v) != STATUS_OK) return fmi2Error;
        value[i] = v != 0.0 ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    if (!core_allowed(COMP, "fmi2SetBoolean", ANY_MODE)) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        const double v = value[i] ? 1.0 : 0.0;
        if (core_set(COMP, TYPE_BOOLEAN, &vr[i], 1, &v) != STATUS_OK) return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    (void)vr; (void)value;
    return nvr == 0 ? fmi2OK : unsupported(c, "fmi2GetInteger (this FMU has no Integer variables)");
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    (void)vr; (void)value;
    return nvr == 0 ? fmi2OK : unsupported(c, "fmi2SetInteger (this FMU has no Integer variables)");
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)vr; (void)value;
    return nvr == 0 ? fmi2OK : unsupported(c, "fmi2GetString (this FMU has no String variables)");
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)vr; (void)value;
    return nvr == 0 ? fmi2OK : unsupported(c, "fmi2SetString (this FMU has no String variables)");
}

/* FMU state: see core.c. */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    return (fmi2Status)core_save_state(COMP, "fmi2GetFMUstate", FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    return (fmi2Status)core_restore_state(COMP, "fmi2SetFMUstate", FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    (void)c;
    core_free_state(FMUstate);
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)c; (void)FMUstate;
    *size = CORE_STATE_SIZE;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    return (fmi2Status)core_serialize_state(COMP, "fmi2SerializeFMUstate", FMUstate, serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size, fmi2FMUstate *FMUstate) {
    return (fmi2Status)core_deserialize_state(COMP, "fmi2DeSerializeFMUstate", serializedState, size, FMUstate);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}

/* Model exchange: not offered. */
fmi2Status fmi2EnterEventMode(fmi2Component c) { return unsupported(c, "fmi2EnterEventMode"); }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo) {
    (void)eventInfo;
    return unsupported(c, "fmi2NewDiscreteStates");
}
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { return unsupported(c, "fmi2EnterContinuousTimeMode"); }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return unsupported(c, "fmi2CompletedIntegratorStep");
}
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    (void)time;
    return unsupported(c, "fmi2SetTime");
}
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    (void)x; (void)nx;
    return unsupported(c, "fmi2SetContinuousStates");
}
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    (void)derivatives; (void)nx;
    return unsupported(c, "fmi2GetDerivatives");
}
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    (void)eventIndicators; (void)ni;
    return unsupported(c, "fmi2GetEventIndicators");
}
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    (void)x; (void)nx;
    return unsupported(c, "fmi2GetContinuousStates");
}
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    (void)x_nominal; (void)nx;
    return unsupported(c, "fmi2GetNominalsOfContinuousStates");
}

/* Co-simulation */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentCommunicationPoint) {
    (void)noSetFMUStatePriorToCurrentCommunicationPoint;
    if (!core_allowed(COMP, "fmi2DoStep", IN(MODE_STEP))) return fmi2Error;
    return (fmi2Status)core_do_step(COMP, currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep (steps are never pending)"); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStatus (steps are never pending)");
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    if (!c) return fmi2Error;
    if (s != fmi2LastSuccessfulTime) return unsupported(c, "fmi2GetRealStatus of this kind");
    *value = COMP->data.value[VR_time];
    return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetIntegerStatus");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetBooleanStatus");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStringStatus");
}
