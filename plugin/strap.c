// flywheel.strap: the device's strap, a passive force and its sensors.
//
// The strap winds on the pulley of the wheel (hinge joint `hinge`, angle θ) and ends at
// the handle (slide joint `slide`, position x, 0 at the home pose where the strap is just
// taut). Its paid-out length is p(θ); its stretch s = x − p(θ), its rate ṡ = ẋ − p′(θ)·ω.
// The tension is T = max(0, k·s + c·ṡ) (model "tension": a strap only pulls) or
// T = k·s + c·ṡ (model "linear"). Its generalized forces, added to qfrc_passive, are the
// negative gradient of s times T: −T on the handle (N) and +p′(θ)·T on the wheel (N m).
//
// The yo-yo turnaround: the strap unwinds as p = r·θ until it is fully out at
// θ_end = L/r; the still-spinning wheel then rewinds it on the other side, so
// p(θ) = L − r·|θ − θ_end| and p′(θ) = −σ·r with σ = sign(θ − θ_end) (σ = −1 at θ_end).
// Only `fw_strap_payout` knows this shape: a pulley whose radius varies with θ (a strap
// winding on itself, a conical drum) replaces it with p(θ) = ∫ r and p′(θ) = ±r(θ).
//
// Config attributes (SI): hinge, slide (joint names), radius r (m), length L (m),
// stiffness k (N/m), damping c (N s/m), model ("tension" or "linear", default tension),
// userdata (optional: the address of two userdata slots, the branch locks below).
//
// Branch locks, for a driver that locates the law's kinks in time: with userdata[adr] = +1
// the tension is k·s + c·ṡ even where negative (the taut branch continued), with −1 it is
// 0 (the slack branch); with userdata[adr + 1] = ±1 the side σ is held at that value, so
// p(θ) = L − σ·r·(θ − θ_end) continues smoothly through the turnaround. 0 (the default,
// and what any tool that does not write userdata leaves): the law as stated.
// Sensors bound to the instance are told apart by the end of their names: *tension (N),
// *stretch (m), *stretch_rate (m/s), *paid_out (m), *lever_arm (p′(θ), m: +r while the
// strap pays out as θ grows, −r past the turnaround), *torque (the strap's torque on the
// wheel, p′(θ)·T, N m), *unclipped_tension (k·s + c·ṡ, N: negative while slack), each of
// dimension 1.
// Plugin state: the stage-weighted tension, wheel torque and k·s + c·ṡ of the current and
// the last step (stage.h): what the integrator applied, for an exact energy account (and,
// where the tension and k·s + c·ṡ differ, a sign that some stage of the step was slack);
// then the parsed config (see fw_strap_get).

#include <stdio.h>
#include <string.h>

#include <mujoco/mjplugin.h>
#include <mujoco/mujoco.h>

#include "stage.h"

#define STRAP_NAME "flywheel.strap"
// stage-weighted quantities: tension T (N), torque on the wheel (N m), k·s + c·ṡ (N)
#define STRAP_NQ 3

enum { Q_TENSION = 0, Q_STRETCH, Q_RATE, Q_PAID_OUT, Q_TORQUE, Q_LEVER_ARM, Q_UNCLIPPED,
       Q_COUNT };

typedef struct {
  int hinge_qpos, hinge_dof, slide_qpos, slide_dof;
  mjtNum radius, length, stiffness, damping, theta_end;
  int linear;
  int userdata;             // address of the two branch locks in userdata, or -1
  int sensor_adr[Q_COUNT];  // sensordata address of the sensor reading each quantity, or -1
} Strap;

typedef struct {
  mjtNum paid_out, slope, stretch, rate, unclipped, tension;
} StrapState;

static const char* strap_attributes[] = {"hinge", "slide", "radius", "length",
                                         "stiffness", "damping", "model", "userdata"};

// Paid-out length p(θ) and its slope p′(θ) = dp/dθ (m, m/rad); `side` ≠ 0 holds σ.
static void fw_strap_payout(const Strap* s, mjtNum theta, mjtNum side, mjtNum* p,
                            mjtNum* slope) {
  if (side != 0.0) {
    *p = s->length - side * s->radius * (theta - s->theta_end);
    *slope = -side * s->radius;
    return;
  }
  mjtNum sigma = theta > s->theta_end ? 1.0 : -1.0;
  *p = s->length - s->radius * fabs(theta - s->theta_end);
  *slope = -sigma * s->radius;
}

static StrapState fw_strap_eval(const Strap* s, const mjData* d) {
  StrapState st;
  mjtNum law = 0.0, side = 0.0;
  if (s->userdata >= 0) {
    law = d->userdata[s->userdata];
    side = d->userdata[s->userdata + 1];
  }
  mjtNum theta = d->qpos[s->hinge_qpos];
  fw_strap_payout(s, theta, side, &st.paid_out, &st.slope);
  st.stretch = d->qpos[s->slide_qpos] - st.paid_out;
  st.rate = d->qvel[s->slide_dof] - st.slope * d->qvel[s->hinge_dof];
  mjtNum t = s->stiffness * st.stretch + s->damping * st.rate;
  st.unclipped = t;
  if (law > 0.0) {
    st.tension = t;  // the taut branch, continued
  } else if (law < 0.0) {
    st.tension = 0.0;  // the slack branch, continued
  } else {
    st.tension = (t < 0.0 && !s->linear) ? 0.0 : t;
  }
  return st;
}

static int ends_with(const char* text, const char* suffix) {
  size_t n = strlen(text), k = strlen(suffix);
  return n >= k && !strcmp(text + n - k, suffix);
}

// Which quantity sensor `id` reads, from the end of its name; -1 if none.
static int fw_strap_sensor_kind(const mjModel* m, int id) {
  const char* name = mj_id2name(m, mjOBJ_SENSOR, id);
  if (!name) return -1;
  if (ends_with(name, "stretch_rate")) return Q_RATE;
  if (ends_with(name, "unclipped_tension")) return Q_UNCLIPPED;
  if (ends_with(name, "tension")) return Q_TENSION;
  if (ends_with(name, "stretch")) return Q_STRETCH;
  if (ends_with(name, "paid_out")) return Q_PAID_OUT;
  if (ends_with(name, "torque")) return Q_TORQUE;
  if (ends_with(name, "lever_arm")) return Q_LEVER_ARM;
  return -1;
}

// The sensordata address of the sensor bound to the instance for each quantity (at most
// one sensor a quantity).
static int fw_strap_sensors(const mjModel* m, int instance, int* adr, char* err, int errsz) {
  for (int q = 0; q < Q_COUNT; q++) adr[q] = -1;
  for (int j = 0; j < m->nsensor; j++) {
    if (m->sensor_type[j] != mjSENS_PLUGIN || m->sensor_plugin[j] != instance) continue;
    const char* name = mj_id2name(m, mjOBJ_SENSOR, j);
    int kind = fw_strap_sensor_kind(m, j);
    if (kind < 0) {
      snprintf(err, errsz, "%s: sensor '%s' must be named *tension, *unclipped_tension, *stretch, "
               "*stretch_rate, *paid_out, *lever_arm or *torque", STRAP_NAME, name ? name : "(unnamed)");
      return -1;
    }
    if (adr[kind] >= 0) {
      snprintf(err, errsz, "%s: sensor '%s' reads the same quantity as another sensor of the "
               "instance", STRAP_NAME, name ? name : "(unnamed)");
      return -1;
    }
    adr[kind] = m->sensor_adr[j];
  }
  return 0;
}

// The parsed config is cached in the plugin state, after the stage sums: a flag, the four
// joint addresses, r, L, k, c, the model flag. Not in plugin_data: MuJoCo's Python bindings
// copy plugin_data verbatim when they unpickle an mjData, so a pointer kept there would be
// freed twice. The state is restored with the rest of the mjData; a state whose cache is
// unset (zeros written by a user) is parsed again on first use.
#define STRAP_CACHE fw_stage_nstate(STRAP_NQ)
#define STRAP_NCACHE (11 + Q_COUNT)

static int fw_strap_parse(const mjModel* m, int instance, Strap* s, char* err, int errsz) {
  const char* p = STRAP_NAME;
  if (fw_read_joint(m, instance, p, "hinge", mjJNT_HINGE, &s->hinge_qpos, &s->hinge_dof, err, errsz) ||
      fw_read_joint(m, instance, p, "slide", mjJNT_SLIDE, &s->slide_qpos, &s->slide_dof, err, errsz) ||
      fw_read_number(m, instance, p, "radius", 1, 0, 0, 1e3, 1, &s->radius, err, errsz) ||
      fw_read_number(m, instance, p, "length", 1, 0, 0, 1e6, 1, &s->length, err, errsz) ||
      fw_read_number(m, instance, p, "stiffness", 1, 0, 0, 1e12, 0, &s->stiffness, err, errsz) ||
      fw_read_number(m, instance, p, "damping", 1, 0, 0, 1e10, 0, &s->damping, err, errsz)) {
    return -1;
  }
  const char* model = mj_getPluginConfig(m, instance, "model");
  if (!model || !model[0] || !strcmp(model, "tension")) {
    s->linear = 0;
  } else if (!strcmp(model, "linear")) {
    s->linear = 1;
  } else {
    snprintf(err, errsz, "%s: attribute 'model' must be 'tension' or 'linear' (got '%s')", p, model);
    return -1;
  }
  s->theta_end = s->length / s->radius;
  if (fw_read_address(m, instance, p, "userdata", 2, &s->userdata, err, errsz)) return -1;
  return fw_strap_sensors(m, instance, s->sensor_adr, err, errsz);
}

static int fw_strap_nstate(const mjModel* m, int instance) { return STRAP_CACHE + STRAP_NCACHE; }

static int fw_strap_nsensordata(const mjModel* m, int instance, int sensor_id) { return 1; }

static void fw_strap_store(const Strap* s, mjtNum* cache) {
  const mjtNum values[10] = {
      1.0, s->hinge_qpos, s->hinge_dof, s->slide_qpos, s->slide_dof,
      s->radius, s->length, s->stiffness, s->damping, s->linear};
  memcpy(cache, values, sizeof(mjtNum) * 10);
  cache[10] = s->userdata;
  for (int q = 0; q < Q_COUNT; q++) cache[11 + q] = s->sensor_adr[q];
}

static Strap fw_strap_get(const mjModel* m, mjData* d, int instance) {
  mjtNum* cache = d->plugin_state + m->plugin_stateadr[instance] + STRAP_CACHE;
  Strap s;
  if (cache[0] != 1.0) {
    char err[300];
    if (fw_strap_parse(m, instance, &s, err, sizeof(err))) mju_error("%s", err);
    fw_strap_store(&s, cache);
    return s;
  }
  s.hinge_qpos = (int)cache[1];
  s.hinge_dof = (int)cache[2];
  s.slide_qpos = (int)cache[3];
  s.slide_dof = (int)cache[4];
  s.radius = cache[5];
  s.length = cache[6];
  s.stiffness = cache[7];
  s.damping = cache[8];
  s.linear = (int)cache[9];
  s.userdata = (int)cache[10];
  for (int q = 0; q < Q_COUNT; q++) s.sensor_adr[q] = (int)cache[11 + q];
  s.theta_end = s.length / s.radius;
  return s;
}

static int fw_strap_init(const mjModel* m, mjData* d, int instance) {
  char err[300];
  Strap s;
  if (fw_strap_parse(m, instance, &s, err, sizeof(err))) {
    mju_warning("%s", err);
    return -1;
  }
  return 0;
}

static void fw_strap_reset(const mjModel* m, mjtNum* plugin_state, void* plugin_data,
                           int instance) {
  memset(plugin_state, 0, sizeof(mjtNum) * (STRAP_CACHE + STRAP_NCACHE));
  Strap s;
  char err[300];
  if (!fw_strap_parse(m, instance, &s, err, sizeof(err))) {
    fw_strap_store(&s, plugin_state + STRAP_CACHE);
  }
}

static void fw_strap_compute(const mjModel* m, mjData* d, int instance, int capability_bit) {
  Strap strap = fw_strap_get(m, d, instance);
  const Strap* s = &strap;
  StrapState st = fw_strap_eval(s, d);
  if (capability_bit & mjPLUGIN_PASSIVE) {
    mjtNum* state = d->plugin_state + m->plugin_stateadr[instance];
    mjtNum weight;
    fw_stage_begin(m, d, state, STRAP_NQ, &weight);
    mjtNum torque = st.slope * st.tension;
    d->qfrc_passive[s->slide_dof] -= st.tension;
    d->qfrc_passive[s->hinge_dof] += torque;
    mjtNum q[STRAP_NQ] = {st.tension, torque, st.unclipped};
    fw_stage_add(state, STRAP_NQ, weight, q);
  }
  if (capability_bit & mjPLUGIN_SENSOR) {
    const mjtNum value[Q_COUNT] = {st.tension, st.stretch, st.rate, st.paid_out,
                                   st.slope * st.tension, st.slope, st.unclipped};
    for (int q = 0; q < Q_COUNT; q++) {
      if (s->sensor_adr[q] >= 0) d->sensordata[s->sensor_adr[q]] = value[q];
    }
  }
}

static void fw_strap_advance(const mjModel* m, mjData* d, int instance) {
  fw_stage_advance(d, d->plugin_state + m->plugin_stateadr[instance], STRAP_NQ);
}

void fw_register_strap(void) {
  mjpPlugin plugin;
  mjp_defaultPlugin(&plugin);
  plugin.name = STRAP_NAME;
  plugin.capabilityflags = mjPLUGIN_PASSIVE | mjPLUGIN_SENSOR;
  plugin.nattribute = sizeof(strap_attributes) / sizeof(strap_attributes[0]);
  plugin.attributes = strap_attributes;
  // The sensors read qpos and qvel only (no derived velocity quantities), so they are
  // computed with the position-stage sensors.
  plugin.needstage = mjSTAGE_POS;
  plugin.nstate = fw_strap_nstate;
  plugin.nsensordata = fw_strap_nsensordata;
  plugin.init = fw_strap_init;
  plugin.reset = fw_strap_reset;
  plugin.compute = fw_strap_compute;
  plugin.advance = fw_strap_advance;
  mjp_registerPlugin(&plugin);
}
