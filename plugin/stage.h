// flywheel-mj engine plugins: shared helpers.
//
// Stage bookkeeping. A plugin's force is evaluated once per step by the one-stage
// integrators (Euler, implicit, implicitfast, discrete) and four times by RK4, at the
// stage times t_k, t_k + h/2, t_k + h/2, t_k + h. Each plugin instance keeps, in its
// plugin state (so in mjSTATE_PLUGIN, saved and restored with the rest of the state):
//
//   state[FW_T_STEP]  time t_k at which the current step's first evaluation happened, s
//   state[FW_STAGE]   how many evaluations of the current step have been seen (0..4)
//   state[FW_ACC+i]   Σ w_j·q_i(stage j) over the current step's evaluations so far
//   state[FW_ACC+n+i] the same sum over the last completed step (copied at `advance`)
//
// with w_j the integrator's stage weights (RK4: 1/6, 1/3, 1/3, 1/6; others: 1). The last
// sum is the value of q_i that the integrator actually applied over the step, which is
// what an exact energy account of the step needs. The stage is recognised from the time:
// an evaluation is a later RK4 stage of the current step only if it is the next one in
// order and its time is t_k + h/2 (stages 2, 3) or t_k + h (stage 4) within 1e-6·h;
// anything else (a new step, or an extra mj_forward at any time) starts a new step there.

#ifndef FLYWHEEL_MJ_PLUGIN_STAGE_H_
#define FLYWHEEL_MJ_PLUGIN_STAGE_H_

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mujoco/mujoco.h>

#define FW_T_STEP 0
#define FW_STAGE 1
#define FW_ACC 2

// Number of plugin-state values for n stage-weighted quantities.
static inline int fw_stage_nstate(int n) { return FW_ACC + 2 * n; }

// Register the evaluation happening now; returns its offset s from the step's start
// (0, h/2 or h exactly) and writes its stage weight. `state` is the instance's plugin
// state holding `n` accumulated quantities.
static inline mjtNum fw_stage_begin(const mjModel* m, const mjData* d, mjtNum* state, int n,
                                    mjtNum* weight) {
  static const mjtNum rk4_offset[4] = {0.0, 0.5, 0.5, 1.0};
  static const mjtNum rk4_weight[4] = {1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0};
  mjtNum h = m->opt.timestep;
  int stage = (int)state[FW_STAGE];
  int later = 0;
  if (m->opt.integrator == mjINT_RK4 && stage >= 1 && stage <= 3) {
    mjtNum s = d->time - state[FW_T_STEP];
    later = fabs(s - rk4_offset[stage] * h) <= 1e-6 * h;
  }
  if (!later) {
    stage = 0;
    state[FW_T_STEP] = d->time;
    for (int i = 0; i < n; i++) state[FW_ACC + i] = 0.0;
  }
  state[FW_STAGE] = stage + 1;
  if (m->opt.integrator == mjINT_RK4) {
    *weight = rk4_weight[stage];
    return rk4_offset[stage] * h;
  }
  *weight = 1.0;
  return 0.0;
}

// Add this evaluation's weighted values q[0..n-1] to the current step's sums.
static inline void fw_stage_add(mjtNum* state, int n, mjtNum weight, const mjtNum* q) {
  for (int i = 0; i < n; i++) state[FW_ACC + i] += weight * q[i];
}

// At the end of a step: the current sums become the last step's; the next evaluation
// starts a new step.
static inline void fw_stage_advance(const mjData* d, mjtNum* state, int n) {
  for (int i = 0; i < n; i++) state[FW_ACC + n + i] = state[FW_ACC + i];
  state[FW_STAGE] = 0;
  state[FW_T_STEP] = d->time;
}

// ---------------------------------------------------------------------------------------
// Config attributes. Each reader returns 0 on success, or writes a one-line message
// naming the plugin, the attribute and the accepted range into `err` and returns -1.

static inline int fw_read_number(const mjModel* m, int instance, const char* plugin,
                                 const char* name, int required, mjtNum fallback,
                                 mjtNum low, mjtNum high, int low_open, mjtNum* out,
                                 char* err, int errsz) {
  const char* text = mj_getPluginConfig(m, instance, name);
  if (!text || !text[0]) {
    if (required) {
      snprintf(err, errsz, "%s: missing attribute '%s' (a number in %s%g, %g])", plugin, name,
               low_open ? "(" : "[", low, high);
      return -1;
    }
    *out = fallback;
    return 0;
  }
  char* end = NULL;
  double value = strtod(text, &end);
  while (end && (*end == ' ' || *end == '\t')) end++;
  int ok = end && end != text && *end == '\0' && isfinite(value) && value <= high &&
           (low_open ? value > low : value >= low);
  if (!ok) {
    snprintf(err, errsz, "%s: attribute '%s' must be a finite number in %s%g, %g] (got '%s')",
             plugin, name, low_open ? "(" : "[", low, high, text);
    return -1;
  }
  *out = value;
  return 0;
}

// A joint named by attribute `name`, of type `type`; writes its qpos and dof addresses.
static inline int fw_read_joint(const mjModel* m, int instance, const char* plugin,
                                const char* name, int type, int* qposadr, int* dofadr,
                                char* err, int errsz) {
  const char* text = mj_getPluginConfig(m, instance, name);
  if (!text || !text[0]) {
    snprintf(err, errsz, "%s: missing attribute '%s' (the name of a %s joint)", plugin, name,
             type == mjJNT_HINGE ? "hinge" : "slide");
    return -1;
  }
  int id = mj_name2id(m, mjOBJ_JOINT, text);
  if (id < 0 || m->jnt_type[id] != type) {
    snprintf(err, errsz, "%s: attribute '%s' must name a %s joint (got '%s')", plugin, name,
             type == mjJNT_HINGE ? "hinge" : "slide", text);
    return -1;
  }
  *qposadr = m->jnt_qposadr[id];
  *dofadr = m->jnt_dofadr[id];
  return 0;
}

// Read the optional attribute `name`: a userdata address with `nslot` slots from it, or
// -1 (the default: none). 0 on success, -1 with the message in err.
static inline int fw_read_address(const mjModel* m, int instance, const char* plugin,
                                  const char* name, int nslot, int* out, char* err, int errsz) {
  mjtNum adr;
  if (fw_read_number(m, instance, plugin, name, 0, -1, -1, 1e9, 0, &adr, err, errsz)) return -1;
  if (adr != floor(adr) || (adr >= 0 && adr + nslot > m->nuserdata)) {
    snprintf(err, errsz, "%s: attribute '%s' must be -1 or an integer address with %d "
             "userdata slots from it (nuserdata = %d, got %g)", plugin, name, nslot,
             (int)m->nuserdata, adr);
    return -1;
  }
  *out = (int)adr;
  return 0;
}

#endif  // FLYWHEEL_MJ_PLUGIN_STAGE_H_
