/* Sizes of the TwoLinkArm model, for the model-independent core (model.h). */
#ifndef MODEL_CONFIG_H
#define MODEL_CONFIG_H

#define MODEL_IDENTIFIER_STRING "TwoLinkArm"
#define N_STATES 4     /* q1, q2, qdot1, qdot2 */
#define N_TIME_TERMS 2 /* terms of the right-hand side that depend on time alone: tau_d1, tau_d2 */
#define MODEL_TIME_TERMS_GRID /* two_link_arm.c has model_time_terms_grid */

#endif
