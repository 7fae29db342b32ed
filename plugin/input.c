// flywheel.input: a user input (torque or force) that RK4's stages see at their own times.
//
// MuJoCo holds ctrl over a whole step, through all of RK4's stages. This actuator takes
// its input over the step as a quadratic in the time s since the step's start,
//
//   u(s) = ctrl + a·s + b·s²,      a, b = userdata[adr], userdata[adr + 1]
//
// so RK4 sees u(0), u(h/2), u(h): the input at its stage times, fourth order against a
// continuous input. With a = b = 0 (the default: nothing writes userdata) it is a plain
// motor whose force is ctrl, held over the step, in every integrator.
//
// A closed-loop user: with v_max = userdata[adr + 2] > 0 (rad/s or m/s), a positive input
// falls with the actuator's velocity v (the joint's, times the gear),
// force = u·max(0, 1 − v/v_max) (a linear force-velocity relation); a negative input
// (braking) is applied as it is. The factor is evaluated at each stage's own velocity, or,
// with userdata[adr + 3] = 1, once from the velocity at the step's start and held over the
// step (a sampled controller: the whole closed-loop torque is then held).
//
// The input is clipped to ctrlrange before the factor, the force to forcerange after it,
// where those are limited. Config attributes: userdata (int, the address adr of the four
// slots; omitted or −1: none, a plain held ctrl) and person (int, the address of the
// person's PERSON_NSLOT slots, or −1). Plugin state: the stage-weighted force of the
// current and the last step (stage.h), the held factor, the person's phase machine, then
// the parsed config (a flag, the actuator id, the two addresses; cached in the state rather
// than behind a plugin_data pointer, as flywheel.strap explains).
//
// A person (a closed-loop user over a fixed range of motion, strap mode), active when the
// person slots hold f_max > 0; ctrl is then ignored. With x and v the actuator's length and
// velocity (the handle's position and speed, m and m/s, gear 1) and g = (1 − fatigue)^rep:
//
//   concentric   F = g·f_max·fv(v)·shape(x): fv = max(0, 1 − v/v_max), or Hill's hyperbola
//                (1 − v/v_max)/(1 + v/(k·v_max)) with curvature k > 0, and the strength
//                curve shape = max(0, 1 + c·(2x/L − 1)) (c = 0: flat; c > 0: stronger
//                towards full extension); until the strap turns the handle back (v < 0
//                after x passed half the range);
//   release      F = 0: the user lets the rewinding strap draw the handle in, until x falls
//                to onset·L;
//   brake        F = min(g·ecc·f_max, m_eff·v²/(2·(x − x_stop))): the constant deceleration
//                that brings the handle (with the wheel behind the taut strap, m_eff =
//                m + I/r²) to rest at x_stop, within the eccentric limit ecc·f_max; until
//                the handle is at rest (v ≥ −v_max/100) or at x_stop: the rep is complete;
//   rest         F = 0 for `rest` s, then the next rep; after `reps` reps, F = 0 for good.
//
// The phase changes only at a step's start (the first evaluation at a new time), so it is
// constant over the step's RK4 stages, and an extra evaluation at the same time (a sensor
// pass, an event stepper's retry) changes nothing. The phase, the rep count and the
// farthest x of the rep are in the plugin state (PERSON_PHASE..), read by the driver.

#include <stdio.h>
#include <string.h>

#include <mujoco/mjplugin.h>
#include <mujoco/mujoco.h>

#include "stage.h"

#define INPUT_NAME "flywheel.input"
#define INPUT_NQ 1  // stage-weighted quantity: the actuator force
#define INPUT_NSLOT 4  // userdata slots per actuator: a, b, v_max, hold

static const char* input_attributes[] = {"userdata", "person"};

// The person's userdata slots, from the "person" address.
enum {
  P_FMAX, P_VMAX, P_HILL, P_ONSET, P_ECC, P_MEFF, P_XSTOP, P_REST, P_REPS, P_FATIGUE,
  P_LENGTH, P_START, P_SHAPE, PERSON_NSLOT
};
// The person's phases.
enum { PH_REST = 0, PH_CON = 1, PH_RELEASE = 2, PH_BRAKE = 3, PH_DONE = 4 };

typedef struct {
  int actuator;  // actuator id
  int userdata;  // address of (a, b, v_max, hold) in userdata, or -1
  int person;    // address of the person's slots in userdata, or -1
} Input;

static int fw_input_parse(const mjModel* m, int instance, Input* in, char* err, int errsz) {
  in->actuator = -1;
  for (int i = 0; i < m->nactuator; i++) {
    if (m->actuator_plugin[i] == instance) {
      in->actuator = i;
      break;
    }
  }
  if (in->actuator < 0) {
    snprintf(err, errsz, "%s: the plugin instance is not attached to an actuator", INPUT_NAME);
    return -1;
  }
  if (fw_read_address(m, instance, INPUT_NAME, "userdata", INPUT_NSLOT, &in->userdata, err,
                      errsz)) {
    return -1;
  }
  return fw_read_address(m, instance, INPUT_NAME, "person", PERSON_NSLOT, &in->person, err, errsz);
}

#define INPUT_FACTOR fw_stage_nstate(INPUT_NQ)  // plugin-state index of the held factor
#define PERSON_PHASE (INPUT_FACTOR + 1)            // phase (PH_*)
#define PERSON_REP (PERSON_PHASE + 1)              // reps completed
#define PERSON_XMAX (PERSON_PHASE + 2)             // farthest x of the rep, m
#define PERSON_UNTIL (PERSON_PHASE + 3)            // end of the rest, s
#define PERSON_TEVAL (PERSON_PHASE + 4)            // time of the last phase update, s
#define PERSON_SEEN (PERSON_PHASE + 5)             // 1 once a phase update has happened
#define INPUT_CACHE (PERSON_PHASE + 6)             // flag, actuator id, the two addresses
#define INPUT_NSTATE (INPUT_CACHE + 4)

static int fw_input_nstate(const mjModel* m, int instance) { return INPUT_NSTATE; }

static Input fw_input_get(const mjModel* m, mjData* d, int instance) {
  mjtNum* cache = d->plugin_state + m->plugin_stateadr[instance] + INPUT_CACHE;
  Input in;
  if (cache[0] != 1.0) {
    char err[300];
    if (fw_input_parse(m, instance, &in, err, sizeof(err))) mju_error("%s", err);
    cache[0] = 1.0;
    cache[1] = in.actuator;
    cache[2] = in.userdata;
    cache[3] = in.person;
    return in;
  }
  in.actuator = (int)cache[1];
  in.userdata = (int)cache[2];
  in.person = (int)cache[3];
  return in;
}

static int fw_input_init(const mjModel* m, mjData* d, int instance) {
  char err[300];
  Input in;
  if (fw_input_parse(m, instance, &in, err, sizeof(err))) {
    mju_warning("%s", err);
    return -1;
  }
  return 0;
}

static void fw_input_reset(const mjModel* m, mjtNum* plugin_state, void* plugin_data,
                           int instance) {
  memset(plugin_state, 0, sizeof(mjtNum) * INPUT_NSTATE);
  Input in;
  char err[300];
  if (!fw_input_parse(m, instance, &in, err, sizeof(err))) {
    plugin_state[INPUT_CACHE] = 1.0;
    plugin_state[INPUT_CACHE + 1] = in.actuator;
    plugin_state[INPUT_CACHE + 2] = in.userdata;
    plugin_state[INPUT_CACHE + 3] = in.person;
  }
}

static mjtNum clip(mjtNum x, const mjtNum* range) {
  return x < range[0] ? range[0] : (x > range[1] ? range[1] : x);
}

// The person's phase update at a step's start (once per time), then the force at this
// evaluation. x, v: the handle's position and velocity, m and m/s.
static mjtNum fw_person_force(const mjModel* m, const mjData* d, const mjtNum* p,
                              mjtNum* state, mjtNum x, mjtNum v) {
  mjtNum t = d->time;
  int phase = (int)state[PERSON_PHASE];
  if (!state[PERSON_SEEN]) {  // first use: rest until the first rep's start
    state[PERSON_SEEN] = 1.0;
    state[PERSON_UNTIL] = p[P_START];
    state[PERSON_TEVAL] = t - 1.0;
  }
  if (t != state[PERSON_TEVAL]) {
    state[PERSON_TEVAL] = t;
    if (phase == PH_REST && t >= state[PERSON_UNTIL]) {
      phase = PH_CON;
      state[PERSON_XMAX] = x;
    } else if (phase == PH_CON && v < 0.0 && state[PERSON_XMAX] > 0.5 * p[P_LENGTH]) {
      phase = PH_RELEASE;
    } else if (phase == PH_RELEASE && x <= p[P_ONSET] * p[P_LENGTH]) {
      phase = PH_BRAKE;
    } else if (phase == PH_BRAKE && (v >= -1e-2 * p[P_VMAX] || x <= p[P_XSTOP])) {
      state[PERSON_REP] += 1.0;
      state[PERSON_UNTIL] = t + p[P_REST];
      phase = state[PERSON_REP] >= p[P_REPS] ? PH_DONE : PH_REST;
    }
    state[PERSON_PHASE] = phase;
  }
  mjtNum g = pow(1.0 - p[P_FATIGUE], state[PERSON_REP]) * p[P_FMAX];
  if (phase == PH_CON) {
    if (x > state[PERSON_XMAX]) state[PERSON_XMAX] = x;
    mjtNum fv = 1.0;
    if (v > 0.0) {
      fv = 1.0 - v / p[P_VMAX];
      if (p[P_HILL] > 0.0) fv /= 1.0 + v / (p[P_HILL] * p[P_VMAX]);
      fv = fv > 0.0 ? fv : 0.0;
    }
    mjtNum shape = 1.0 + p[P_SHAPE] * (2.0 * x / p[P_LENGTH] - 1.0);  // strength over the range
    return g * fv * (shape > 0.0 ? shape : 0.0);
  }
  if (phase == PH_BRAKE && v < 0.0) {
    mjtNum gap = x - p[P_XSTOP], floor_gap = 1e-3 * p[P_LENGTH];
    mjtNum need = p[P_MEFF] * v * v / (2.0 * (gap > floor_gap ? gap : floor_gap));
    mjtNum limit = g * p[P_ECC];
    return need < limit ? need : limit;
  }
  return 0.0;
}

static void fw_input_compute(const mjModel* m, mjData* d, int instance, int capability_bit) {
  Input input = fw_input_get(m, d, instance);
  const Input* in = &input;
  int id = in->actuator;
  int uadr = m->actuator_ctrladr[id], oadr = m->actuator_outadr[id];
  mjtNum* state = d->plugin_state + m->plugin_stateadr[instance];
  mjtNum weight;
  mjtNum s = fw_stage_begin(m, d, state, INPUT_NQ, &weight);
  mjtNum u = d->ctrl[uadr], vmax = 0.0;
  int hold = 0;
  if (in->userdata >= 0) {
    const mjtNum* coef = d->userdata + in->userdata;
    if (coef[0] != 0.0 || coef[1] != 0.0) u += s * (coef[0] + s * coef[1]);
    vmax = coef[2];
    hold = coef[3] != 0.0;
  }
  if (in->person >= 0 && d->userdata[in->person + P_FMAX] > 0.0) {
    mjtNum gear = m->actuator_gear[6 * id];
    u = fw_person_force(m, d, d->userdata + in->person, state, d->actuator_length[oadr] / gear,
                        d->actuator_velocity[oadr] / gear);
    vmax = 0.0;
  }
  if (m->actuator_ctrllimited[uadr]) u = clip(u, m->actuator_ctrlrange + 2 * uadr);
  if (vmax > 0.0) {
    mjtNum factor;
    if (hold && state[FW_STAGE] > 1) {
      factor = state[INPUT_FACTOR];  // a later stage: the factor of the step's start
    } else {
      factor = 1.0 - d->actuator_velocity[oadr] / vmax;
      factor = factor > 0.0 ? factor : 0.0;
      state[INPUT_FACTOR] = factor;
    }
    if (u > 0.0) u *= factor;
  }
  if (m->actuator_forcelimited[id]) u = clip(u, m->actuator_forcerange + 2 * id);
  d->actuator_force[oadr] = u;
  fw_stage_add(state, INPUT_NQ, weight, &u);
}

static void fw_input_advance(const mjModel* m, mjData* d, int instance) {
  fw_stage_advance(d, d->plugin_state + m->plugin_stateadr[instance], INPUT_NQ);
}

void fw_register_input(void) {
  mjpPlugin plugin;
  mjp_defaultPlugin(&plugin);
  plugin.name = INPUT_NAME;
  plugin.capabilityflags = mjPLUGIN_ACTUATOR;
  plugin.nattribute = sizeof(input_attributes) / sizeof(input_attributes[0]);
  plugin.attributes = input_attributes;
  plugin.nstate = fw_input_nstate;
  plugin.init = fw_input_init;
  plugin.reset = fw_input_reset;
  plugin.compute = fw_input_compute;
  plugin.advance = fw_input_advance;
  mjp_registerPlugin(&plugin);
}
