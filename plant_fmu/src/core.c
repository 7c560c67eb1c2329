/* Model-independent FMU core: variable table, modes, get/set with checks, and the fixed-step RK4
 * integrator that fills a communication step with equal sub-steps and splits it at time events. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"

const VariableInfo variable_info[N_VARIABLES] = {
#define FLOAT64(name, causality, start, min, max, unit, description) \
    {#name, TYPE_FLOAT64, CAUSALITY_##causality, start, min, max},
#define BOOLEAN(name, causality, start, description) {#name, TYPE_BOOLEAN, CAUSALITY_##causality, start, 0, 1},
#define UINT64(name, causality, start, description) \
    {#name, TYPE_UINT64, CAUSALITY_##causality, start, 0, UNBOUNDED},
#include "variables.def"
#undef FLOAT64
#undef BOOLEAN
#undef UINT64
};

static const char *mode_name[] = {"instantiated", "initialization mode", "step mode", "terminated", "event mode",
                                  "continuous-time mode"};

/* Two times closer than this are the same instant: communication points are computed by importers
 * as t0 + k*h and carry rounding error far below it. */
static double same_instant_tolerance(double t) { return 1e-10 * fmax(1.0, fabs(t)); }

void core_log(const ModelInstance *comp, Status status, const char *category, const char *format, ...) {
    if (!comp || !comp->log) return;
    if (status == STATUS_OK && !comp->logging_on) return; /* errors and warnings are always logged */
    char message[512];
    va_list args;
    va_start(args, format);
    vsnprintf(message, sizeof message, format, args);
    va_end(args);
    comp->log(comp, status, category, message);
}

ModelInstance *core_instantiate(const char *instance_name, const char *resource_dir, LogFunction log,
                                void *environment, bool logging_on) {
    ModelInstance *comp = calloc(1, sizeof *comp);
    if (!comp) return NULL;
    const char *name = instance_name ? instance_name : MODEL_IDENTIFIER_STRING;
    comp->instance_name = malloc(strlen(name) + 1);
    if (!comp->instance_name) {
        free(comp);
        return NULL;
    }
    strcpy(comp->instance_name, name);
    comp->log = log;
    comp->environment = environment;
    comp->logging_on = logging_on;
    if (!model_load(comp, resource_dir)) {
        free(comp->instance_name);
        free(comp);
        return NULL;
    }
    core_reset(comp);
    return comp;
}

void core_free(ModelInstance *comp) {
    if (!comp) return;
    model_unload(comp);
    free(comp->instance_name);
    free(comp);
}

void core_reset(ModelInstance *comp) {
    for (int vr = 0; vr < N_VARIABLES; vr++) comp->data.value[vr] = variable_info[vr].start;
    comp->data.load_active = false;
    comp->data.outputs_stale = false;
    comp->data.mode = MODE_INSTANTIATED;
    model_initialize(comp);
}

bool core_allowed(const ModelInstance *comp, const char *function, unsigned allowed_modes) {
    if (!comp) return false;
    if (!(allowed_modes & IN(comp->data.mode))) {
        core_log(comp, STATUS_ERROR, "logStatusError", "%s must not be called in %s", function,
                 mode_name[comp->data.mode]);
        return false;
    }
    return true;
}

Status core_enter_initialization(ModelInstance *comp, double start_time) {
    if (!isfinite(start_time)) {
        core_log(comp, STATUS_ERROR, "logStatusError", "start time must be finite, got %g", start_time);
        return STATUS_ERROR;
    }
    V(time) = start_time;
    comp->data.mode = MODE_INITIALIZATION;
    return STATUS_OK;
}

Status core_exit_initialization(ModelInstance *comp) {
    model_initialize(comp);
    comp->data.load_active = false;
    if (model_next_event(comp, -INFINITY) <= V(time) + same_instant_tolerance(V(time)))
        model_handle_event(comp, V(time));
    model_update_outputs(comp, V(time));
    comp->data.outputs_stale = false;
    comp->data.mode = MODE_STEP;
    return STATUS_OK;
}

static bool vr_valid(const ModelInstance *comp, unsigned int vr, VariableType type) {
    static const char *type_name[] = {"Float64", "Boolean", "UInt64"};
    if (vr >= N_VARIABLES || variable_info[vr].type != type) {
        core_log(comp, STATUS_ERROR, "logStatusError", "unknown value reference %u for a %s variable", vr,
                 type_name[type]);
        return false;
    }
    return true;
}

Status core_get(ModelInstance *comp, VariableType type, const unsigned int vr[], size_t n, double out[]) {
    if (comp->data.mode == MODE_INSTANTIATED || comp->data.mode == MODE_INITIALIZATION) {
        /* outputs during initialization follow the parameters set so far */
        model_initialize(comp);
        model_update_outputs(comp, V(time));
    } else if (comp->data.outputs_stale) {
        /* outputs with direct feedthrough (the accelerations) follow inputs set since the last step */
        model_update_outputs(comp, V(time));
    }
    comp->data.outputs_stale = false;
    for (size_t i = 0; i < n; i++) {
        if (!vr_valid(comp, vr[i], type)) return STATUS_ERROR;
        out[i] = comp->data.value[vr[i]];
    }
    return STATUS_OK;
}

Status core_set(ModelInstance *comp, VariableType type, const unsigned int vr[], size_t n, const double in[]) {
    /* check all first, so a rejected call changes nothing */
    for (size_t i = 0; i < n; i++) {
        if (!vr_valid(comp, vr[i], type)) return STATUS_ERROR;
        const VariableInfo *info = &variable_info[vr[i]];
        switch (info->causality) {
        case CAUSALITY_structuralParameter:
            if (comp->data.mode != MODE_INSTANTIATED) {
                core_log(comp, STATUS_ERROR, "logStatusError",
                         "structural parameter %s can only be set before initialization", info->name);
                return STATUS_ERROR;
            }
            break;
        case CAUSALITY_parameter:
            if (comp->data.mode != MODE_INSTANTIATED && comp->data.mode != MODE_INITIALIZATION) {
                core_log(comp, STATUS_ERROR, "logStatusError",
                         "parameter %s is fixed and can only be set before the end of initialization", info->name);
                return STATUS_ERROR;
            }
            break;
        case CAUSALITY_input:
            if (comp->data.mode == MODE_TERMINATED) {
                core_log(comp, STATUS_ERROR, "logStatusError", "input %s set after termination", info->name);
                return STATUS_ERROR;
            }
            break;
        default:
            core_log(comp, STATUS_ERROR, "logStatusError", "variable %s is not settable (it is an %s)", info->name,
                     info->causality == CAUSALITY_output ? "output" : "independent variable");
            return STATUS_ERROR;
        }
        if (!isfinite(in[i])) {
            core_log(comp, STATUS_ERROR, "logStatusError", "%s must be finite, got %g", info->name, in[i]);
            return STATUS_ERROR;
        }
        const char *problem = model_check(comp, (ValueReference)vr[i], in[i]);
        if (problem) {
            core_log(comp, STATUS_ERROR, "logStatusError", "%s %s, got %g", info->name, problem, in[i]);
            return STATUS_ERROR;
        }
        /* the declared bounds hold for an importer that ignores modelDescription.xml's min and max */
        if (in[i] < info->min || in[i] > info->max) {
            const bool low = in[i] < info->min;
            core_log(comp, STATUS_ERROR, "logStatusError", "%s must be %s %g (its declared %s), got %g", info->name,
                     low ? ">=" : "<=", low ? info->min : info->max, low ? "min" : "max", in[i]);
            return STATUS_ERROR;
        }
    }
    for (size_t i = 0; i < n; i++) {
        comp->data.value[vr[i]] = in[i];
        if (variable_info[vr[i]].causality == CAUSALITY_input) comp->data.outputs_stale = true;
    }
    return STATUS_OK;
}

/* Classical fourth-order Runge-Kutta over one sub-step of length h, given the time-only terms at its
 * start, midpoint and end. */
static void rk4_step(const ModelInstance *comp, double h, double x[N_STATES], const double terms_start[N_TIME_TERMS],
                     const double terms_mid[N_TIME_TERMS], const double terms_end[N_TIME_TERMS]) {
    double k1[N_STATES], k2[N_STATES], k3[N_STATES], k4[N_STATES], xs[N_STATES];
    model_derivatives(comp, terms_start, x, k1);
    for (int i = 0; i < N_STATES; i++) xs[i] = x[i] + 0.5 * h * k1[i];
    model_derivatives(comp, terms_mid, xs, k2);
    for (int i = 0; i < N_STATES; i++) xs[i] = x[i] + 0.5 * h * k2[i];
    model_derivatives(comp, terms_mid, xs, k3);
    for (int i = 0; i < N_STATES; i++) xs[i] = x[i] + h * k3[i];
    model_derivatives(comp, terms_end, xs, k4);
    for (int i = 0; i < N_STATES; i++) x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

/* The time-only terms at t0 + j dt, j < count: the model's own grid (one trigonometric evaluation
 * per block, not per stage) when it has one. */
static void time_terms_grid(const ModelInstance *comp, double t0, double dt, int count, double terms[][N_TIME_TERMS]) {
#ifdef MODEL_TIME_TERMS_GRID
    model_time_terms_grid(comp, t0, dt, count, terms);
#else
    for (int j = 0; j < count; j++) model_time_terms(comp, t0 + j * dt, terms[j]);
#endif
}

/* Equal sub-steps no longer than max_step fill [t_from, t_to]; the terms at their stage times (every
 * half sub-step) come in blocks of up to GRID_SUBSTEPS sub-steps. */
#define GRID_SUBSTEPS ((TIME_TERMS_GRID_MAX - 1) / 2)
static void integrate_segment(const ModelInstance *comp, double t_from, double t_to, double x[N_STATES]) {
    const double span = t_to - t_from;
    if (span <= 0.0) return;
    const double n_steps = ceil(span / V(max_step) * (1.0 - 1e-12));
    const double h = span / n_steps;
    double terms[TIME_TERMS_GRID_MAX][N_TIME_TERMS];
    for (double k0 = 0.0; k0 < n_steps; k0 += GRID_SUBSTEPS) {
        const int count = (int)fmin(GRID_SUBSTEPS, n_steps - k0);
        time_terms_grid(comp, t_from + k0 * h, 0.5 * h, 2 * count + 1, terms);
        for (int k = 0; k < count; k++) rk4_step(comp, h, x, terms[2 * k], terms[2 * k + 1], terms[2 * k + 2]);
    }
}

Status core_do_step(ModelInstance *comp, double current_time, double step_size) {
    const double tol = same_instant_tolerance(current_time);
    if (!isfinite(step_size) || step_size <= 0.0) {
        core_log(comp, STATUS_ERROR, "logStatusError", "communication step size must be > 0, got %g", step_size);
        return STATUS_ERROR;
    }
    if (fabs(current_time - V(time)) > tol) {
        core_log(comp, STATUS_ERROR, "logStatusError",
                 "doStep from t = %.17g s, but the FMU is at t = %.17g s", current_time, V(time));
        return STATUS_ERROR;
    }
    /* equal sub-steps fill each segment: events add at most one sub-step per segment to this count */
    const double n_substeps = ceil(step_size / V(max_step));
    if (!(n_substeps <= MAX_SUBSTEPS_PER_STEP)) {
        core_log(comp, STATUS_ERROR, "logStatusError",
                 "a communication step of %g s with max_step = %g s needs %.3g RK4 sub-steps, more than the "
                 "%.0f allowed per step: raise max_step or shorten the step", step_size, V(max_step), n_substeps,
                 MAX_SUBSTEPS_PER_STEP);
        return STATUS_ERROR;
    }
    const double t_end = current_time + step_size;
    double x[N_STATES];
    memcpy(x, comp->data.x, sizeof x);

    double t = current_time;
    while (t < t_end) {
        const double t_event = model_next_event(comp, t);
        if (t_event <= t + same_instant_tolerance(t)) { /* an event due now: handled events move on */
            model_handle_event(comp, t);
            continue;
        }
        const double t_segment_end = t_event < t_end - same_instant_tolerance(t_end) ? t_event : t_end;
        integrate_segment(comp, t, t_segment_end, x);
        t = t_segment_end;
        if (fabs(t - t_event) <= same_instant_tolerance(t)) model_handle_event(comp, t);
    }

    for (int i = 0; i < N_STATES; i++) {
        if (!isfinite(x[i])) {
            core_log(comp, STATUS_ERROR, "logStatusError",
                     "the state became non-finite during the step from t = %g s (input torques too large?)", current_time);
            return STATUS_ERROR;
        }
    }
    memcpy(comp->data.x, x, sizeof x);
    V(time) = t_end;
    model_update_outputs(comp, t_end);
    comp->data.outputs_stale = false;
    return STATUS_OK;
}

size_t core_state_count(const ModelInstance *comp) {
    size_t index[N_STATES];
    return model_continuous_states(comp, index);
}

void core_set_time(ModelInstance *comp, double t) {
    V(time) = t;
    comp->data.outputs_stale = true;
}

/* Copies between the importer's state vector x (n values) and data.x, in either direction. */
static Status map_states(ModelInstance *comp, const char *what, double x[], size_t n, bool to_model) {
    size_t index[N_STATES];
    const size_t count = model_continuous_states(comp, index);
    if (n != count) {
        core_log(comp, STATUS_ERROR, "logStatusError", "%s: %zu continuous states given, the model has %zu", what, n,
                 count);
        return STATUS_ERROR;
    }
    for (size_t k = 0; k < n; k++) {
        if (to_model) comp->data.x[index[k]] = x[k];
        else x[k] = comp->data.x[index[k]];
    }
    return STATUS_OK;
}

Status core_set_states(ModelInstance *comp, const double x[], size_t n) {
    for (size_t k = 0; k < n; k++) {
        if (!isfinite(x[k])) {
            core_log(comp, STATUS_ERROR, "logStatusError", "continuous state %zu must be finite, got %g", k, x[k]);
            return STATUS_ERROR;
        }
    }
    comp->data.outputs_stale = true;
    return map_states(comp, "setting the continuous states", (double *)x, n, true); /* only read */
}

Status core_get_states(ModelInstance *comp, double x[], size_t n) {
    return map_states(comp, "getting the continuous states", x, n, false);
}

Status core_get_derivatives(ModelInstance *comp, double dx[], size_t n) {
    double terms[N_TIME_TERMS], all[N_STATES];
    size_t index[N_STATES];
    const size_t count = model_continuous_states(comp, index);
    if (n != count) {
        core_log(comp, STATUS_ERROR, "logStatusError", "derivatives of %zu states asked, the model has %zu", n, count);
        return STATUS_ERROR;
    }
    model_time_terms(comp, V(time), terms);
    model_derivatives(comp, terms, comp->data.x, all);
    for (size_t k = 0; k < n; k++) dx[k] = all[index[k]];
    return STATUS_OK;
}

double core_update_discrete_states(ModelInstance *comp) {
    const double t = V(time);
    while (model_next_event(comp, t) <= t + same_instant_tolerance(t)) model_handle_event(comp, t);
    comp->data.outputs_stale = true;
    return model_next_event(comp, t);
}

/* A state written over *state when given one, else newly allocated. */
Status core_save_state(ModelInstance *comp, const char *function, void **state) {
    if (!core_allowed(comp, function, ANY_MODE)) return STATUS_ERROR;
    if (!*state && !(*state = malloc(CORE_STATE_SIZE))) return STATUS_FATAL;
    memcpy(*state, &comp->data, CORE_STATE_SIZE);
    return STATUS_OK;
}

Status core_restore_state(ModelInstance *comp, const char *function, const void *state) {
    if (!core_allowed(comp, function, ANY_MODE)) return STATUS_ERROR;
    if (!state) {
        core_log(comp, STATUS_ERROR, "logStatusError", "%s: no FMU state given", function);
        return STATUS_ERROR;
    }
    memcpy(&comp->data, state, CORE_STATE_SIZE);
    return STATUS_OK;
}

void core_free_state(void **state) {
    if (!state) return;
    free(*state);
    *state = NULL;
}

Status core_serialize_state(ModelInstance *comp, const char *function, const void *state, void *out,
                            size_t size) {
    if (!state || size != CORE_STATE_SIZE) {
        core_log(comp, STATUS_ERROR, "logStatusError", "%s: a state serializes to %zu bytes, not %zu", function,
                 (size_t)CORE_STATE_SIZE, size);
        return STATUS_ERROR;
    }
    memcpy(out, state, CORE_STATE_SIZE);
    return STATUS_OK;
}

Status core_deserialize_state(ModelInstance *comp, const char *function, const void *in, size_t size,
                              void **state) {
    if (size != CORE_STATE_SIZE) {
        core_log(comp, STATUS_ERROR, "logStatusError", "%s: a serialized state has %zu bytes, not %zu", function,
                 (size_t)CORE_STATE_SIZE, size);
        return STATUS_ERROR;
    }
    if (!*state && !(*state = malloc(CORE_STATE_SIZE))) return STATUS_FATAL;
    memcpy(*state, in, CORE_STATE_SIZE);
    return STATUS_OK;
}
