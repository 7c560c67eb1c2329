/* Sizes of the UrdfArm model (urdf_arm.c), for the model-independent core (plant_fmu/src/model.h).
 * The variables are laid out for MAX_JOINTS joints whatever the arm: its dynamics are generated for it
 * (arm_aba.h), its joint count, damping, friction and limits read from the FMU's resources at
 * instantiation, and the variables of joints beyond its count are never used. */
#ifndef MODEL_CONFIG_H
#define MODEL_CONFIG_H

#define MODEL_IDENTIFIER_STRING "UrdfArm"
#define MAX_JOINTS 12
#define N_STATES (2 * MAX_JOINTS)  /* q1..q12, then qdot1..qdot12 */
#define N_TIME_TERMS MAX_JOINTS    /* the disturbance torque of each joint */
#define ARM_FILE "arm.txt"         /* in the resources folder, written by plant_fmu/urdf/arm_file.py */

#endif
