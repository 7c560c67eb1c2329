/* FMI 3.0 model exchange glue: the importer's integrator (FMPy's CVODE, say) asks core.c for the
 * derivatives of the continuous states; time events (the load change) are announced by
 * fmi3UpdateDiscreteStates. No state events: there are no event indicators. Model independent. */
#include <math.h>

#include "fmi3_glue.h"

#define COMP ((ModelInstance *)instance)
#define ME_MODES (IN(MODE_EVENT) | IN(MODE_CONTINUOUS_TIME))

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)visible;
    ModelInstance *comp = fmi3_instantiate(instanceName, instantiationToken, resourcePath, loggingOn,
                                           instanceEnvironment, logMessage);
    if (comp) comp->model_exchange = true;
    return comp;
}

static bool is_model_exchange(fmi3Instance instance, const char *function) {
    if (!instance) return false;
    if (!COMP->model_exchange) {
        fmi3_unsupported(instance, function);
        return false;
    }
    return true;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    if (!is_model_exchange(instance, "fmi3EnterEventMode (co-simulation without event mode)")) return fmi3Error;
    if (!core_allowed(COMP, "fmi3EnterEventMode", IN(MODE_CONTINUOUS_TIME))) return fmi3Error;
    COMP->data.mode = MODE_EVENT;
    return fmi3OK;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    if (!is_model_exchange(instance, "fmi3UpdateDiscreteStates")) return fmi3Error;
    if (!core_allowed(COMP, "fmi3UpdateDiscreteStates", IN(MODE_EVENT))) return fmi3Error;
    const double next = core_update_discrete_states(COMP);
    if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (nominalsOfContinuousStatesChanged) *nominalsOfContinuousStatesChanged = fmi3False;
    if (valuesOfContinuousStatesChanged) *valuesOfContinuousStatesChanged = fmi3False; /* events change no state */
    if (nextEventTimeDefined) *nextEventTimeDefined = isfinite(next) ? fmi3True : fmi3False;
    if (nextEventTime) *nextEventTime = isfinite(next) ? next : 0.0;
    return fmi3OK;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    if (!is_model_exchange(instance, "fmi3EnterContinuousTimeMode")) return fmi3Error;
    if (!core_allowed(COMP, "fmi3EnterContinuousTimeMode", IN(MODE_EVENT))) return fmi3Error;
    COMP->data.mode = MODE_CONTINUOUS_TIME;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!is_model_exchange(instance, "fmi3CompletedIntegratorStep")) return fmi3Error;
    if (!core_allowed(COMP, "fmi3CompletedIntegratorStep", IN(MODE_CONTINUOUS_TIME))) return fmi3Error;
    if (enterEventMode) *enterEventMode = fmi3False; /* no step events */
    if (terminateSimulation) *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    if (!is_model_exchange(instance, "fmi3SetTime")) return fmi3Error;
    if (!core_allowed(COMP, "fmi3SetTime", ME_MODES)) return fmi3Error;
    if (!isfinite(time)) {
        core_log(COMP, STATUS_ERROR, "logStatusError", "fmi3SetTime: time must be finite, got %g", time);
        return fmi3Error;
    }
    core_set_time(COMP, time);
    return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[], size_t nContinuousStates) {
    if (!is_model_exchange(instance, "fmi3SetContinuousStates")) return fmi3Error;
    if (!core_allowed(COMP, "fmi3SetContinuousStates", IN(MODE_CONTINUOUS_TIME))) return fmi3Error;
    return (fmi3Status)core_set_states(COMP, continuousStates, nContinuousStates);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[], size_t nContinuousStates) {
    if (!is_model_exchange(instance, "fmi3GetContinuousStateDerivatives")) return fmi3Error;
    if (!core_allowed(COMP, "fmi3GetContinuousStateDerivatives", ANY_MODE)) return fmi3Error;
    return (fmi3Status)core_get_derivatives(COMP, derivatives, nContinuousStates);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    (void)eventIndicators;
    if (!is_model_exchange(instance, "fmi3GetEventIndicators")) return fmi3Error;
    return nEventIndicators == 0 ? fmi3OK : fmi3_unsupported(instance, "fmi3GetEventIndicators (there are none)");
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    if (!is_model_exchange(instance, "fmi3GetContinuousStates")) return fmi3Error;
    if (!core_allowed(COMP, "fmi3GetContinuousStates", ANY_MODE)) return fmi3Error;
    return (fmi3Status)core_get_states(COMP, continuousStates, nContinuousStates);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates) {
    if (!is_model_exchange(instance, "fmi3GetNominalsOfContinuousStates")) return fmi3Error;
    if (nContinuousStates != core_state_count(COMP)) {
        core_log(COMP, STATUS_ERROR, "logStatusError", "fmi3GetNominalsOfContinuousStates: %zu states asked, not %zu",
                 nContinuousStates, core_state_count(COMP));
        return fmi3Error;
    }
    for (size_t k = 0; k < nContinuousStates; k++) nominals[k] = 1.0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    if (!is_model_exchange(instance, "fmi3GetNumberOfEventIndicators")) return fmi3Error;
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    if (!is_model_exchange(instance, "fmi3GetNumberOfContinuousStates")) return fmi3Error;
    *nContinuousStates = core_state_count(COMP);
    return fmi3OK;
}
