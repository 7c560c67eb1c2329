/* What the FMI 3 glue's two files (fmi3Functions.c, fmi3ModelExchange.c) share. */
#ifndef FMI3_GLUE_H
#define FMI3_GLUE_H

#include "fmi3Functions.h"
#include "model.h"

/* A new instance after checking the token; NULL (with an error logged) if it cannot be made */
ModelInstance *fmi3_instantiate(fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
                                fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                fmi3LogMessageCallback logMessage);
/* Logs that the function is not supported and returns fmi3Error */
fmi3Status fmi3_unsupported(fmi3Instance instance, const char *function);

#endif
