// flywheel-mj engine plugins: registration when the library is loaded.
//
// flywheel_mj/plugin.py loads this library from the `mujoco.plugins` entry point, which
// `import mujoco` calls, so every process with flywheel-mj installed knows the plugins.
// A plugin shares the engine's ABI: if the engine is not the version whose headers this
// library was compiled against, nothing is registered (flywheel_mj.plugin says why).

#include <mujoco/mjplugin.h>
#include <mujoco/mujoco.h>

#include <string.h>

void fw_register_strap(void);
void fw_register_input(void);
int fw_strap_state_index(const char* what);
int fw_input_state_index(const char* what);

// The plugin-state layout, so that Python reads it instead of restating it: the index in
// an instance's plugin state of record `what` of plugin `plugin` ("flywheel.strap":
// "last", "nstate"; "flywheel.input": "last", "phase", "rep", "xmax", "nstate"), or -1.
int flywheel_mj_state_index(const char* plugin, const char* what) {
  if (!plugin || !what) return -1;
  if (!strcmp(plugin, "flywheel.strap")) return fw_strap_state_index(what);
  if (!strcmp(plugin, "flywheel.input")) return fw_input_state_index(what);
  return -1;
}

// The mjVERSION_HEADER this library was compiled against.
int flywheel_mj_plugin_abi(void) { return mjVERSION_HEADER; }

// 1 if the plugins were registered on load, 0 if the engine version did not match.
static int registered = 0;
int flywheel_mj_plugin_registered(void) { return registered; }

mjPLUGIN_LIB_INIT(flywheel_mj) {
  if (mj_version() != mjVERSION_HEADER) return;
  // Another copy of this library (a second installation) may have registered first.
  if (!mjp_getPlugin("flywheel.strap", NULL)) fw_register_strap();
  if (!mjp_getPlugin("flywheel.input", NULL)) fw_register_input();
  registered = 1;
}
