/* The model-independent core of the FMU: the instance, its variables and the calls the FMI 2 and
 * FMI 3 glue make. The physics (the model_* functions at the end) lives in the model's C file
 * (two_link_arm.c; urdf_arm.c of plant_fmu/urdf), its sizes in model_config.h beside it. */
#ifndef MODEL_H
#define MODEL_H

#include <math.h>
#include <stdbool.h>
#include <stddef.h>

#include "model_config.h" /* MODEL_IDENTIFIER_STRING, N_STATES, N_TIME_TERMS of the model */
#include "model_token.h" /* INSTANTIATION_TOKEN, written by the build from variables.def */

/* Everything declared here stays inside the binary, which exports the FMI functions alone: calls
 * between core.c and the model's C file are direct, not through the PLT (ended at the end). */
#if defined(__GNUC__) && !defined(_WIN32)
#pragma GCC visibility push(hidden)
#endif
/* A communication step that would need more RK4 sub-steps than this (step size / max_step) is refused
 * with an error: it bounds the time one doStep can take (about 0.5 s on the development machine). */
#define MAX_SUBSTEPS_PER_STEP 1000000.0
#define UNBOUNDED HUGE_VAL /* a variable's min or max in variables.def that bounds nothing */

typedef enum {
#define FLOAT64(name, causality, start, min, max, unit, description) VR_##name,
#define BOOLEAN(name, causality, start, description) VR_##name,
#define UINT64(name, causality, start, description) VR_##name,
#include "variables.def"
#undef FLOAT64
#undef BOOLEAN
#undef UINT64
    N_VARIABLES
} ValueReference;

/* UInt64: structural parameters (FMI 3 array sizes), held as doubles like every value */
typedef enum { TYPE_FLOAT64, TYPE_BOOLEAN, TYPE_UINT64 } VariableType;
typedef enum {
    CAUSALITY_independent, CAUSALITY_structuralParameter, CAUSALITY_parameter, CAUSALITY_input, CAUSALITY_output
} Causality;

typedef struct {
    const char *name;
    VariableType type;
    Causality causality;
    double start;
    double min, max; /* admissible values, as modelDescription.xml declares them */
} VariableInfo;

extern const VariableInfo variable_info[N_VARIABLES];

/* Same numbering as fmi2Status and fmi3Status. */
typedef enum { STATUS_OK, STATUS_WARNING, STATUS_DISCARD, STATUS_ERROR, STATUS_FATAL } Status;

/* MODE_EVENT and MODE_CONTINUOUS_TIME: FMI 3 model exchange only */
typedef enum {
    MODE_INSTANTIATED, MODE_INITIALIZATION, MODE_STEP, MODE_TERMINATED, MODE_EVENT, MODE_CONTINUOUS_TIME
} Mode;

/* Everything a saved FMU state holds: plain data, so it can be copied and serialized with memcpy. */
typedef struct {
    double value[N_VARIABLES]; /* by value reference; booleans as 0/1 */
    double x[N_STATES];        /* continuous state */
    bool load_active;          /* discrete state: the load change has happened */
    bool outputs_stale;        /* an input was set since the outputs were computed */
    Mode mode;
} ModelData;

struct ModelInstance;
typedef void (*LogFunction)(const struct ModelInstance *comp, Status status, const char *category,
                            const char *message);

typedef struct ModelInstance {
    ModelData data;
    char *instance_name;
    LogFunction log; /* set by the FMI glue */
    void *model;     /* the model's constant data, from its resources (model_load); NULL if it has none */
    void *environment; /* the importer's callbacks (FMI 2) or instance environment (FMI 3) */
    bool logging_on;
    bool model_exchange; /* instantiated for FMI 3 model exchange: the importer integrates */
} ModelInstance;

#define V(name) (comp->data.value[VR_##name])

/* core.c */
/* resource_dir: the FMU's resources folder as a native path (NULL: unknown) */
ModelInstance *core_instantiate(const char *instance_name, const char *resource_dir, LogFunction log,
                                void *environment, bool logging_on);
void core_free(ModelInstance *comp);
void core_reset(ModelInstance *comp);
void core_log(const ModelInstance *comp, Status status, const char *category, const char *format, ...);
Status core_enter_initialization(ModelInstance *comp, double start_time);
Status core_exit_initialization(ModelInstance *comp);
Status core_get(ModelInstance *comp, VariableType type, const unsigned int vr[], size_t n, double out[]);
Status core_set(ModelInstance *comp, VariableType type, const unsigned int vr[], size_t n, const double in[]);
Status core_do_step(ModelInstance *comp, double current_time, double step_size);
#define IN(mode) (1u << (mode))
#define ANY_MODE (IN(MODE_INSTANTIATED) | IN(MODE_INITIALIZATION) | IN(MODE_STEP) | IN(MODE_TERMINATED) \
                  | IN(MODE_EVENT) | IN(MODE_CONTINUOUS_TIME))
/* Logs an error and returns false when comp is NULL or not in one of allowed_modes (a mask of IN()). */
bool core_allowed(const ModelInstance *comp, const char *function, unsigned allowed_modes);

/* Model exchange (core.c): the importer sets time and continuous state, the core answers with the
 * derivatives and handles time events. States are numbered as model_continuous_states orders them. */
size_t core_state_count(const ModelInstance *comp);
void core_set_time(ModelInstance *comp, double t);
Status core_set_states(ModelInstance *comp, const double x[], size_t n);
Status core_get_states(ModelInstance *comp, double x[], size_t n);
Status core_get_derivatives(ModelInstance *comp, double dx[], size_t n);
/* Handles an event due now; the next time event, or INFINITY */
double core_update_discrete_states(ModelInstance *comp);

/* FMU states (core.c): copies of ModelData, plain data, serialized as its bytes. function names the
 * FMI call for error messages. */
#define CORE_STATE_SIZE sizeof(ModelData)
Status core_save_state(ModelInstance *comp, const char *function, void **state);
Status core_restore_state(ModelInstance *comp, const char *function, const void *state);
void core_free_state(void **state);
Status core_serialize_state(ModelInstance *comp, const char *function, const void *state, void *out,
                            size_t size);
Status core_deserialize_state(ModelInstance *comp, const char *function, const void *in, size_t size,
                              void **state);

/* the model's C file: the physics */
/* Reads the model's constant data into comp->model (false, with an error logged: no instance) */
bool model_load(ModelInstance *comp, const char *resource_dir);
void model_unload(ModelInstance *comp);
/* Values an FMI 3 array variable holds (consecutive value references from vr on); 1 for a scalar */
size_t model_array_size(const ModelInstance *comp, unsigned int vr);
/* The continuous states of model exchange: their count, and the index in data.x of each */
size_t model_continuous_states(const ModelInstance *comp, size_t index[N_STATES]);
const char *model_check(const ModelInstance *comp, ValueReference vr, double value); /* NULL if admissible */
void model_initialize(ModelInstance *comp);                /* state and outputs from parameters */
/* The right-hand side is split so the integrator evaluates the time-only terms once per distinct time
 * (RK4's two midpoint stages share one, and a sub-step's last stage is the next one's first). */
void model_time_terms(const ModelInstance *comp, double t, double terms[N_TIME_TERMS]);
/* Optional (a model_config.h defining MODEL_TIME_TERMS_GRID has it): the terms at t0 + j dt for
 * j < count (count <= TIME_TERMS_GRID_MAX), the RK4 stage times of consecutive sub-steps, each within
 * 1e-12 of model_time_terms there; without it the core calls model_time_terms at each. */
#define TIME_TERMS_GRID_MAX 33
void model_time_terms_grid(const ModelInstance *comp, double t0, double dt, int count,
                           double terms[][N_TIME_TERMS]);
void model_derivatives(const ModelInstance *comp, const double terms[N_TIME_TERMS], const double x[N_STATES],
                       double dx[N_STATES]);
double model_next_event(const ModelInstance *comp, double t); /* next time event after t, or INFINITY */
void model_handle_event(ModelInstance *comp, double t);
void model_update_outputs(ModelInstance *comp, double t);

#if defined(__GNUC__) && !defined(_WIN32)
#pragma GCC visibility pop
#endif

#endif
