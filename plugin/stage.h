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

// ---------------------------------------------------------------------------------------
// Safe reads of user-writable doubles (userdata, plugin state): a conversion to int of a
// NaN or of a value out of range is undefined in C, so every such read goes through here.

// `value` as an int in [low, high] if it is an integer there; else `fallback`, and *bad = 1.
static inline int fw_to_int(mjtNum value, int low, int high, int fallback, int* bad) {
  if (!(value >= low && value <= high) || value != floor(value)) {
    *bad = 1;
    return fallback;
  }
  return (int)value;
}

#define FW_T_STEP 0
#define FW_STAGE 1
#define FW_ACC 2

// Number of plugin-state values for n stage-weighted quantities.
static inline int fw_stage_nstate(int n) { return FW_ACC + 2 * n; }

// Register the evaluation happening now; returns its offset s from the step's start
// (0, h/2 or h exactly) and writes its stage weight and its index in the step (0: the
// step's start, 1..3: RK4's later stages). `state` is the instance's plugin
// state holding `n` accumulated quantities.
static inline mjtNum fw_stage_begin(const mjModel* m, const mjData* d, mjtNum* state, int n,
                                    mjtNum* weight, int* index) {
  static const mjtNum rk4_offset[4] = {0.0, 0.5, 0.5, 1.0};
  static const mjtNum rk4_weight[4] = {1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0};
  mjtNum h = m->opt.timestep;
  int bad = 0;  // a stage count written from outside (mj_setState) that is no count: a new step
  int stage = fw_to_int(state[FW_STAGE], 0, 4, 0, &bad);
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
  *index = stage;
  if (m->opt.integrator == mjINT_RK4) {
    *weight = rk4_weight[stage];
    return rk4_offset[stage] * h;
  }
  *weight = 1.0;
  return 0.0;
}

// The stage weight of evaluation `index` of a step (RK4: 1/6, 1/3, 1/3, 1/6; others: 1).
static inline mjtNum fw_stage_weight(const mjModel* m, int index) {
  static const mjtNum rk4_weight[4] = {1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0};
  if (m->opt.integrator != mjINT_RK4) return 1.0;
  return index >= 0 && index < 4 ? rk4_weight[index] : 0.0;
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

// ---------------------------------------------------------------------------------------
// Parsed config, one per (mjData, instance), owned by the plugin.
//
// MuJoCo's convention keeps a plugin's parsed config behind d->plugin_data[instance],
// made by `init` and freed by `destroy`. But MuJoCo's Python bindings, unpickling an
// MjData, make a new mjData (whose `init` sets its own pointer) and then overwrite its
// whole buffer, plugin_data included, with the pickled bytes: the pointer of the data that
// was pickled, freed when that one is (or meaningless in another process). So the pointer
// in d->plugin_data is never trusted here: each translation unit keeps its own table of
// the configs it made, keyed by (mjData address, instance), and `compute` finds its config
// there (a per-thread cache of the last lookups, checked against a generation counter
// that every insertion and removal bumps, keeps the lookup off the lock). `destroy` frees
// the table's config for its (d, instance), whatever d->plugin_data holds. mj_copyData
// keeps the destination's own pointers (and calls `copy`), so a copy needs nothing more.

typedef struct {
  const mjData* d;
  int instance;
  void* config;
} FwOwned;

typedef struct {
  FwOwned* entry;
  int n, cap;
  volatile char lock;
  unsigned long generation;
} FwTable;

#define FW_CACHE 8
typedef struct {
  const mjData* d;
  int instance;
  void* config;
  unsigned long generation;
} FwCached;

static inline void fw_table_lock(FwTable* t) {
  while (__atomic_test_and_set(&t->lock, __ATOMIC_ACQUIRE)) {
  }
}

static inline void fw_table_unlock(FwTable* t) { __atomic_clear(&t->lock, __ATOMIC_RELEASE); }

// Record `config` as the config of (d, instance); 0 on success, -1 if out of memory.
static inline int fw_table_add(FwTable* t, const mjData* d, int instance, void* config) {
  fw_table_lock(t);
  if (t->n == t->cap) {
    int cap = t->cap ? 2 * t->cap : 16;
    FwOwned* grown = (FwOwned*)realloc(t->entry, sizeof(FwOwned) * cap);
    if (!grown) {
      fw_table_unlock(t);
      return -1;
    }
    t->entry = grown;
    t->cap = cap;
  }
  t->entry[t->n].d = d;
  t->entry[t->n].instance = instance;
  t->entry[t->n].config = config;
  t->n++;
  __atomic_add_fetch(&t->generation, 1, __ATOMIC_RELEASE);
  fw_table_unlock(t);
  return 0;
}

// Remove and return the config of (d, instance) (NULL if none: the caller frees it).
static inline void* fw_table_take(FwTable* t, const mjData* d, int instance) {
  void* config = NULL;
  fw_table_lock(t);
  for (int i = 0; i < t->n; i++) {
    if (t->entry[i].d == d && t->entry[i].instance == instance) {
      config = t->entry[i].config;
      t->entry[i] = t->entry[--t->n];
      break;
    }
  }
  __atomic_add_fetch(&t->generation, 1, __ATOMIC_RELEASE);
  fw_table_unlock(t);
  return config;
}

// The config of (d, instance), or NULL; `cache` is the caller's per-thread cache.
static inline void* fw_table_get(FwTable* t, FwCached* cache, const mjData* d, int instance) {
  unsigned long generation = __atomic_load_n(&t->generation, __ATOMIC_ACQUIRE);
  FwCached* c = cache + (instance & (FW_CACHE - 1));
  if (c->d == d && c->instance == instance && c->generation == generation && c->config) {
    return c->config;
  }
  void* config = NULL;
  fw_table_lock(t);
  generation = t->generation;
  for (int i = 0; i < t->n; i++) {
    if (t->entry[i].d == d && t->entry[i].instance == instance) {
      config = t->entry[i].config;
      break;
    }
  }
  fw_table_unlock(t);
  c->d = d;
  c->instance = instance;
  c->config = config;
  c->generation = generation;
  return config;
}

#endif  // FLYWHEEL_MJ_PLUGIN_STAGE_H_
