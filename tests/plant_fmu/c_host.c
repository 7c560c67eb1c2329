/* A minimal C importer of the TwoLinkArm binary, as another tool would load it: dlopen with every
 * symbol resolved at once (RTLD_NOW), so a library the binary needs but does not name fails here.
 * Built without -lm on purpose: the binary must bring its own libm.
 *
 *   c_host 3|2 BINARY TOKEN VR_TAU1 VR_Q1 N_STEPS STEP_S TAU1_NM
 *
 * Sets tau1, takes N_STEPS co-simulation steps of STEP_S and prints q1 (rad) with 17 digits. */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"

static void *library;

static void *symbol(const char *name) {
    void *address = dlsym(library, name);
    if (!address) {
        fprintf(stderr, "missing symbol %s: %s\n", name, dlerror());
        exit(3);
    }
    return address;
}

static void log_fmi3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env;
    fprintf(stderr, "[%d %s] %s\n", (int)status, category, message);
}

static void log_fmi2(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                 fmi2String message, ...) {
    (void)env; (void)name;
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%d %s] ", (int)status, category);
    vfprintf(stderr, message, args);
    fputc('\n', stderr);
    va_end(args);
}

#define CHECK(call)                                                         \
    do {                                                                    \
        if ((call) != 0) {                                                  \
            fprintf(stderr, "%s failed\n", #call);                          \
            return 4;                                                       \
        }                                                                   \
    } while (0)

static int run_fmi3(const char *token, unsigned vr_tau1, unsigned vr_q1, int n_steps, double h, double tau1) {
    fmi3InstantiateCoSimulationTYPE *instantiate = symbol("fmi3InstantiateCoSimulation");
    fmi3EnterInitializationModeTYPE *enter_init = symbol("fmi3EnterInitializationMode");
    fmi3ExitInitializationModeTYPE *exit_init = symbol("fmi3ExitInitializationMode");
    fmi3SetFloat64TYPE *set = symbol("fmi3SetFloat64");
    fmi3GetFloat64TYPE *get = symbol("fmi3GetFloat64");
    fmi3DoStepTYPE *do_step = symbol("fmi3DoStep");
    fmi3FreeInstanceTYPE *free_instance = symbol("fmi3FreeInstance");

    fmi3Instance fmu = instantiate("host", token, NULL, fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0,
                                   NULL, log_fmi3, NULL);
    if (!fmu) return 5;
    CHECK(enter_init(fmu, fmi3False, 0.0, 0.0, fmi3False, 0.0));
    CHECK(exit_init(fmu));
    const fmi3ValueReference tau_vr = vr_tau1, q_vr = vr_q1;
    CHECK(set(fmu, &tau_vr, 1, &tau1, 1));
    fmi3Boolean event, terminate, early;
    fmi3Float64 last, q1;
    for (int k = 0; k < n_steps; k++) CHECK(do_step(fmu, k * h, h, fmi3True, &event, &terminate, &early, &last));
    CHECK(get(fmu, &q_vr, 1, &q1, 1));
    free_instance(fmu);
    printf("%.17g\n", q1);
    return 0;
}

static int run_fmi2(const char *token, unsigned vr_tau1, unsigned vr_q1, int n_steps, double h, double tau1) {
    fmi2InstantiateTYPE *instantiate = symbol("fmi2Instantiate");
    fmi2SetupExperimentTYPE *setup = symbol("fmi2SetupExperiment");
    fmi2EnterInitializationModeTYPE *enter_init = symbol("fmi2EnterInitializationMode");
    fmi2ExitInitializationModeTYPE *exit_init = symbol("fmi2ExitInitializationMode");
    fmi2SetRealTYPE *set = symbol("fmi2SetReal");
    fmi2GetRealTYPE *get = symbol("fmi2GetReal");
    fmi2DoStepTYPE *do_step = symbol("fmi2DoStep");
    fmi2FreeInstanceTYPE *free_instance = symbol("fmi2FreeInstance");

    const fmi2CallbackFunctions callbacks = {log_fmi2, calloc, free, NULL, NULL};
    fmi2Component fmu = instantiate("host", fmi2CoSimulation, token, NULL, &callbacks, fmi2False, fmi2False);
    if (!fmu) return 5;
    CHECK(setup(fmu, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CHECK(enter_init(fmu));
    CHECK(exit_init(fmu));
    const fmi2ValueReference tau_vr = vr_tau1, q_vr = vr_q1;
    CHECK(set(fmu, &tau_vr, 1, &tau1));
    fmi2Real q1;
    for (int k = 0; k < n_steps; k++) CHECK(do_step(fmu, k * h, h, fmi2True));
    CHECK(get(fmu, &q_vr, 1, &q1));
    free_instance(fmu);
    printf("%.17g\n", q1);
    return 0;
}

int main(int argc, char **argv) {
    if (argc != 9) {
        fprintf(stderr, "usage: %s 3|2 BINARY TOKEN VR_TAU1 VR_Q1 N_STEPS STEP_S TAU1_NM\n", argv[0]);
        return 2;
    }
    library = dlopen(argv[2], RTLD_NOW | RTLD_LOCAL);
    if (!library) {
        fprintf(stderr, "dlopen failed: %s\n", dlerror());
        return 6;
    }
    const unsigned vr_tau1 = (unsigned)strtoul(argv[4], NULL, 10), vr_q1 = (unsigned)strtoul(argv[5], NULL, 10);
    const int n_steps = atoi(argv[6]);
    const double h = strtod(argv[7], NULL), tau1 = strtod(argv[8], NULL);
    const int status = argv[1][0] == '3' ? run_fmi3(argv[3], vr_tau1, vr_q1, n_steps, h, tau1)
                                         : run_fmi2(argv[3], vr_tau1, vr_q1, n_steps, h, tau1);
    dlclose(library);
    return status;
}
