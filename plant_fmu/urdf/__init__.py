"""A plant FMU of any serial arm a URDF describes: the URDF read into an arm file among the FMU's
resources (urdf_reader, arm_file), the arm's articulated-body algorithm generated as C with its
constants as literals (aba_codegen on tracer), the C model (c/urdf_arm.c on the shared core of
plant_fmu/src) and its variables and model description, built by build.build_urdf_fmu."""
