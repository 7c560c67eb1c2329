/* FMI 3.0 glue: maps the FMI 3 API onto core.c. Model independent. Co-simulation here, model
 * exchange in fmi3ModelExchange.c. Scheduled execution is not offered; its functions exist (importers
 * resolve every symbol) and report an error. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmi3_glue.h"
#include "model.h"

#define COMP ((ModelInstance *)instance)

typedef struct {
    fmi3LogMessageCallback log_message;
    fmi3InstanceEnvironment environment;
} Fmi3Environment;

static void log_fmi3(const ModelInstance *comp, Status status, const char *category, const char *message) {
    const Fmi3Environment *env = comp->environment;
    if (env->log_message) env->log_message(env->environment, (fmi3Status)status, category, message);
}

fmi3Status fmi3_unsupported(fmi3Instance instance, const char *function) {
    core_log(COMP, STATUS_ERROR, "logStatusError", "%s is not supported by this FMU", function);
    return fmi3Error;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    (void)nCategories;
    (void)categories;
    if (!instance) return fmi3Error;
    COMP->logging_on = loggingOn;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    if (eventModeUsed) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError", "event mode is not supported");
        return NULL;
    }
    return fmi3_instantiate(instanceName, instantiationToken, resourcePath, loggingOn, instanceEnvironment, logMessage);
}

ModelInstance *fmi3_instantiate(fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
                                fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                fmi3LogMessageCallback logMessage) {
    if (!instantiationToken || strcmp(instantiationToken, INSTANTIATION_TOKEN) != 0) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "instantiation token does not match this binary (" INSTANTIATION_TOKEN ")");
        return NULL;
    }
    Fmi3Environment *env = malloc(sizeof *env);
    if (!env) return NULL;
    env->log_message = logMessage;
    env->environment = instanceEnvironment;
    ModelInstance *comp = core_instantiate(instanceName, resourcePath, log_fmi3, env, loggingOn);
    if (!comp) free(env);
    return comp;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError", "scheduled execution is not supported");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    if (!instance) return;
    free(COMP->environment);
    core_free(COMP);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (!core_allowed(COMP, "fmi3EnterInitializationMode", IN(MODE_INSTANTIATED))) return fmi3Error;
    return (fmi3Status)core_enter_initialization(COMP, startTime);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    if (!core_allowed(COMP, "fmi3ExitInitializationMode", IN(MODE_INITIALIZATION))) return fmi3Error;
    const Status status = core_exit_initialization(COMP);
    if (COMP->model_exchange) COMP->data.mode = MODE_EVENT; /* model exchange goes on in event mode */
    return (fmi3Status)status;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    if (!core_allowed(COMP, "fmi3Terminate", IN(MODE_STEP) | IN(MODE_EVENT) | IN(MODE_CONTINUOUS_TIME))) return fmi3Error;
    COMP->data.mode = MODE_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    if (!instance) return fmi3Error;
    core_reset(COMP);
    return fmi3OK;
}

/* An array variable's values have consecutive value references inside the FMU, from the array's own
 * on (model_array_size): a call naming arrays is one on those scalars, so core.c sees scalars only.
 * Returns the scalar references (buffer, or allocated when more are needed: free it if != buffer), or
 * NULL with an error logged. */
#define EXPANDED_ON_STACK 64
static unsigned int *expand_arrays(ModelInstance *comp, const char *function, const fmi3ValueReference vr[],
                                   size_t nvr, size_t n_values, unsigned int buffer[EXPANDED_ON_STACK]) {
    size_t count = 0;
    for (size_t i = 0; i < nvr; i++) count += model_array_size(comp, vr[i]);
    if (count != n_values) {
        core_log(comp, STATUS_ERROR, "logStatusError", "%s: the %zu value references hold %zu values, not %zu",
                 function, nvr, count, n_values);
        return NULL;
    }
    unsigned int *scalars = count <= EXPANDED_ON_STACK ? buffer : malloc(count * sizeof *scalars);
    if (!scalars) return NULL;
    size_t k = 0;
    for (size_t i = 0; i < nvr; i++)
        for (size_t e = 0, size = model_array_size(comp, vr[i]); e < size; e++) scalars[k++] = vr[i] + (unsigned)e;
    return scalars;
}

/* Get or set n_values doubles of the variables (scalars or arrays) valueReferences names. */
static fmi3Status float64_values(fmi3Instance instance, const char *function, VariableType type,
                                 const fmi3ValueReference valueReferences[], size_t nValueReferences,
                                 double values[], size_t nValues, bool set) {
    if (!core_allowed(COMP, function, ANY_MODE)) return fmi3Error;
    unsigned int buffer[EXPANDED_ON_STACK];
    unsigned int *scalars = expand_arrays(COMP, function, valueReferences, nValueReferences, nValues, buffer);
    if (!scalars) return fmi3Error;
    const Status status = set ? core_set(COMP, type, scalars, nValues, values)
                              : core_get(COMP, type, scalars, nValues, values);
    if (scalars != buffer) free(scalars);
    return (fmi3Status)status;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Float64 values[], size_t nValues) {
    return float64_values(instance, "fmi3GetFloat64", TYPE_FLOAT64, valueReferences, nValueReferences, values,
                          nValues, false);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Float64 values[], size_t nValues) {
    return float64_values(instance, "fmi3SetFloat64", TYPE_FLOAT64, valueReferences, nValueReferences,
                          (double *)values, nValues, true); /* core_set only reads them */
}

/* UInt64: structural parameters, scalars (a UInt64 beyond 2^53 is refused by no model: none is that big) */
fmi3Status fmi3GetUInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         fmi3UInt64 values[], size_t nValues) {
    if (!core_allowed(COMP, "fmi3GetUInt64", ANY_MODE)) return fmi3Error;
    if (nValues != nValueReferences) return fmi3_unsupported(instance, "fmi3GetUInt64 of array variables");
    for (size_t i = 0; i < nValueReferences; i++) {
        double value;
        if (core_get(COMP, TYPE_UINT64, &valueReferences[i], 1, &value) != STATUS_OK) return fmi3Error;
        values[i] = (fmi3UInt64)value;
    }
    return fmi3OK;
}

fmi3Status fmi3SetUInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const fmi3UInt64 values[], size_t nValues) {
    if (!core_allowed(COMP, "fmi3SetUInt64", ANY_MODE)) return fmi3Error;
    if (nValues != nValueReferences) return fmi3_unsupported(instance, "fmi3SetUInt64 of array variables");
    for (size_t i = 0; i < nValueReferences; i++) {
        const double value = (double)values[i];
        if (core_set(COMP, TYPE_UINT64, &valueReferences[i], 1, &value) != STATUS_OK) return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Boolean values[], size_t nValues) {
    if (!core_allowed(COMP, "fmi3GetBoolean", ANY_MODE)) return fmi3Error;
    if (nValues != nValueReferences) return fmi3_unsupported(instance, "fmi3GetBoolean of array variables");
    for (size_t i = 0; i < nValueReferences; i++) {
        double value;
        if (core_get(COMP, TYPE_BOOLEAN, &valueReferences[i], 1, &value) != STATUS_OK) return fmi3Error;
        values[i] = value != 0.0;
    }
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Boolean values[], size_t nValues) {
    if (!core_allowed(COMP, "fmi3SetBoolean", ANY_MODE)) return fmi3Error;
    if (nValues != nValueReferences) return fmi3_unsupported(instance, "fmi3SetBoolean of array variables");
    for (size_t i = 0; i < nValueReferences; i++) {
        const double value = values[i] ? 1.0 : 0.0;
        if (core_set(COMP, TYPE_BOOLEAN, &valueReferences[i], 1, &value) != STATUS_OK) return fmi3Error;
    }
    return fmi3OK;
}

/* Variable types no model of this core has: any value reference is unknown. */
#define NO_VARIABLES_OF_TYPE(Type, ValueType, Const)                                                           \
    fmi3Status fmi3##Type(fmi3Instance instance, const fmi3ValueReference valueReferences[],                  \
                          size_t nValueReferences, Const ValueType values[], size_t nValues) {                 \
        (void)valueReferences; (void)values; (void)nValues;                                                     \
        if (nValueReferences == 0) return fmi3OK;                                                              \
        return fmi3_unsupported(instance, "fmi3" #Type " (this FMU has no such variables)");                       \
    }
NO_VARIABLES_OF_TYPE(GetFloat32, fmi3Float32, )
NO_VARIABLES_OF_TYPE(GetInt8, fmi3Int8, )
NO_VARIABLES_OF_TYPE(GetUInt8, fmi3UInt8, )
NO_VARIABLES_OF_TYPE(GetInt16, fmi3Int16, )
NO_VARIABLES_OF_TYPE(GetUInt16, fmi3UInt16, )
NO_VARIABLES_OF_TYPE(GetInt32, fmi3Int32, )
NO_VARIABLES_OF_TYPE(GetUInt32, fmi3UInt32, )
NO_VARIABLES_OF_TYPE(GetInt64, fmi3Int64, )
NO_VARIABLES_OF_TYPE(GetString, fmi3String, )
NO_VARIABLES_OF_TYPE(SetFloat32, fmi3Float32, const)
NO_VARIABLES_OF_TYPE(SetInt8, fmi3Int8, const)
NO_VARIABLES_OF_TYPE(SetUInt8, fmi3UInt8, const)
NO_VARIABLES_OF_TYPE(SetInt16, fmi3Int16, const)
NO_VARIABLES_OF_TYPE(SetUInt16, fmi3UInt16, const)
NO_VARIABLES_OF_TYPE(SetInt32, fmi3Int32, const)
NO_VARIABLES_OF_TYPE(SetUInt32, fmi3UInt32, const)
NO_VARIABLES_OF_TYPE(SetInt64, fmi3Int64, const)
NO_VARIABLES_OF_TYPE(SetString, fmi3String, const)
#undef NO_VARIABLES_OF_TYPE

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)valueReferences; (void)valueSizes; (void)values; (void)nValues;
    return nValueReferences == 0 ? fmi3OK : fmi3_unsupported(instance, "fmi3GetBinary (this FMU has no such variables)");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    (void)valueReferences; (void)valueSizes; (void)values; (void)nValues;
    return nValueReferences == 0 ? fmi3OK : fmi3_unsupported(instance, "fmi3SetBinary (this FMU has no such variables)");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[]) {
    (void)valueReferences; (void)values;
    return nValueReferences == 0 ? fmi3OK : fmi3_unsupported(instance, "fmi3GetClock (this FMU has no clocks)");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[]) {
    (void)valueReferences; (void)values;
    return nValueReferences == 0 ? fmi3OK : fmi3_unsupported(instance, "fmi3SetClock (this FMU has no clocks)");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference; (void)nDependencies;
    return fmi3_unsupported(instance, "fmi3GetNumberOfVariableDependencies");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    return fmi3_unsupported(instance, "fmi3GetVariableDependencies");
}

/* FMU state: see core.c. */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    return (fmi3Status)core_save_state(COMP, "fmi3GetFMUState", FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    return (fmi3Status)core_restore_state(COMP, "fmi3SetFMUState", FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    (void)instance;
    core_free_state(FMUState);
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    (void)instance; (void)FMUState;
    *size = CORE_STATE_SIZE;
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size) {
    return (fmi3Status)core_serialize_state(COMP, "fmi3SerializeFMUState", FMUState, serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size, fmi3FMUState *FMUState) {
    return (fmi3Status)core_deserialize_state(COMP, "fmi3DeserializeFMUState", serializedState, size, FMUState);
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return fmi3_unsupported(instance, "fmi3GetDirectionalDerivative");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return fmi3_unsupported(instance, "fmi3GetAdjointDerivative");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) { return fmi3_unsupported(instance, "fmi3EnterConfigurationMode"); }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) { return fmi3_unsupported(instance, "fmi3ExitConfigurationMode"); }

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers;
    return fmi3_unsupported(instance, "fmi3GetIntervalDecimal (this FMU has no clocks)");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions; (void)qualifiers;
    return fmi3_unsupported(instance, "fmi3GetIntervalFraction (this FMU has no clocks)");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) {
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return fmi3_unsupported(instance, "fmi3GetShiftDecimal (this FMU has no clocks)");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return fmi3_unsupported(instance, "fmi3GetShiftFraction (this FMU has no clocks)");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[]) {
    (void)valueReferences; (void)nValueReferences; (void)intervals;
    return fmi3_unsupported(instance, "fmi3SetIntervalDecimal (this FMU has no clocks)");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return fmi3_unsupported(instance, "fmi3SetIntervalFraction (this FMU has no clocks)");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) {
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return fmi3_unsupported(instance, "fmi3SetShiftDecimal (this FMU has no clocks)");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return fmi3_unsupported(instance, "fmi3SetShiftFraction (this FMU has no clocks)");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) { return fmi3_unsupported(instance, "fmi3EvaluateDiscreteStates"); }

/* Co-simulation */
fmi3Status fmi3EnterStepMode(fmi3Instance instance) { return fmi3_unsupported(instance, "fmi3EnterStepMode (no event mode)"); }

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    return fmi3_unsupported(instance, "fmi3GetOutputDerivatives");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!core_allowed(COMP, "fmi3DoStep", IN(MODE_STEP))) return fmi3Error;
    const Status status = core_do_step(COMP, currentCommunicationPoint, communicationStepSize);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = COMP->data.value[VR_time];
    return (fmi3Status)status;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return fmi3_unsupported(instance, "fmi3ActivateModelPartition");
}
