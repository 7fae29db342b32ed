<!--
  flywheel-mj: a flywheel (isoinertial) exercise device.

  One wheel + pulley assembly on a horizontal axle (hinge `axle`, along +y), a strap
  leaving the top of the pulley toward +x, and a handle on a slide joint along +x.
  Pulling the handle in +x unwinds the strap and turns the wheel in +θ.

  The strap and the user inputs are engine plugins of flywheel-mj (`flywheel.strap`,
  `flywheel.input`; the C source is in plugin/ of the repository): with flywheel-mj
  installed, `import mujoco` registers them, so this file loads in any MuJoCo tool.

  The numbers here are the seed device (models/README.md says where each comes
  from); flywheel_mj.model rewrites the parameter-dependent ones through MjSpec.
  Units: SI throughout (m, kg, s, rad, N, N m).
-->
<mujoco model="flywheel">
  <compiler angle="radian" autolimits="true"/>

  <extension>
    <!-- The strap: tension T = max(0, k·s + c·ṡ) on the stretch s = x − p(θ), with the
         paid-out length p(θ) of the winding law (plugin/strap.c, models/README.md): the
         strap unwinds from the drum (radius r0 = radius, growing with the turns by
         thickness/2π, or from radius to wound_radius on a cone), and at full length L the
         anchor turns round the shaft over half a turn (turnaround="anchor"; "kink": the
         textbook yo-yo that reverses at once). Its forces are passive forces on the handle
         slide and the hinge; its tension, stretch, stretch rate, paid-out length and lever
         arm p′(θ) are the plugin sensors below. -->
    <plugin plugin="flywheel.strap">
      <instance name="strap">
        <config key="hinge" value="hinge"/>
        <config key="slide" value="handle_slide"/>
        <config key="radius" value="0.12"/>
        <config key="length" value="0.4"/>
        <config key="stiffness" value="2e4"/>
        <config key="damping" value="50"/>
        <config key="model" value="tension"/>
        <config key="userdata" value="8"/>
        <config key="thickness" value="0"/>
        <config key="turnaround" value="anchor"/>
      </instance>
    </plugin>
    <!-- The user's inputs (actuators below). -->
    <plugin plugin="flywheel.input"/>
  </extension>

  <!-- userdata: how each user actuator's input varies over a step, (a, b, v_max, hold) for
       user_torque at 0..3 and for user_force at 4..7: u(s) = ctrl + a·s + b·s² at the time s
       since the step's start (so RK4's stages see the input at their own times), and, with
       v_max > 0, a force-velocity factor max(0, 1 − v/v_max) on a pulling input, at each
       stage (hold = 0) or held from the step's start (hold = 1). All zero (nothing written):
       ctrl held over the step, as for a motor. Slots 8, 9: the strap's branch locks (tension
       law, piece; models/README.md), written only by a driver that locates the strap's
       kinks in time; 0: the law as stated (slot 8: +1 taut, −1 slack continued; slot 9:
       −1 the first wound side, +1 the second, +2 the anchor's half turn continued). Slots 10..31: a person pulling the handle
       (user_force), all zero: none (f_max, v_max, Hill curvature, brake onset, eccentric
       plateau, moving mass (handle and body), stop position, rest, reps, fatigue per rep,
       range of motion, first start, strength curve, force rise time, force fall time,
       inertia, anchor radius, wound radius, weight held, eccentric speed, brake firmness,
       reaction time;
       SI units; plugin/input.c and models/README.md). Slot 32: the person's decision lock,
       written only by a driver that locates the strap's events inside a grid step (1: the
       person keeps the phase and the law's pieces decided at the grid step's start; 0: a
       step's start decides them, as in a plain mj_step loop). -->
  <size nuserdata="33"/>

  <!-- RK4 at 1 ms is the default; the driver sets integrator and timestep per run.
       Autoreset is disabled so that a diverging run leaves NaN behind instead of
       silently starting over (the driver checks for it). One no-slip iteration holds a
       stuck wheel exactly still (without it the soft friction constraint creeps). No geom
       collides (the "flywheel" class below), so the contact pipeline is off: the same
       numbers bit for bit, 11% less time per step (an RK4 step of `mujoco.rollout`
       measured at 26.3 against 23.5 us). -->
  <option timestep="0.001" integrator="RK4" noslip_iterations="1">
    <flag autoreset="disable" contact="disable"/>
  </option>

  <visual>
    <global offwidth="1920" offheight="1080"/>
  </visual>

  <asset>
    <material name="steel" rgba="0.55 0.57 0.60 1" specular="0.6" shininess="0.6"/>
    <material name="wheel_paint" rgba="0.16 0.18 0.22 1" specular="0.3"/>
    <material name="marker_red" rgba="0.95 0.08 0.05 1" emission="0.6"/>
    <material name="marker_white" rgba="0.95 0.95 0.95 1" emission="0.4"/>
    <material name="strap_webbing" rgba="0.95 0.65 0.10 1"/>
    <material name="frame_paint" rgba="0.20 0.35 0.55 1"/>
    <material name="grip" rgba="0.08 0.08 0.08 1"/>
  </asset>

  <default>
    <default class="flywheel">
      <!-- No contacts anywhere: the device's dynamics are its joints and its strap. -->
      <geom contype="0" conaffinity="0" group="2"/>
      <default class="frame">
        <geom material="frame_paint"/>
      </default>
      <default class="wheel">
        <!-- Viscous damping b (N m s) and Coulomb friction τ_c (N m) of the axle.
             The friction constraint is made as hard as MuJoCo allows: impedance 0.9999
             and time constant 2·dt (0.002 s at the default 1 ms; the driver rescales it
             with dt). With MuJoCo's defaults (0.9, 0.95; 0.02 s) the friction fades below
             ~0.01 rad/s and a coasting wheel stops exponentially, ~4e-3 rad/s off the
             Coulomb law's linear stop (measured, τ_c = 0.2 N m). -->
        <!-- damping="b k": the passive torque −(b·ω + k·ω|ω|), k the drag (N m s²). -->
        <joint type="hinge" axis="0 1 0" damping="0.03 0" frictionloss="0.02" armature="0"
               solreffriction="0.002 1" solimpfriction="0.9999 0.9999 0.001 0.5 2"/>
        <geom type="cylinder" material="wheel_paint"/>
        <default class="marker">
          <geom type="box" material="marker_red"/>
        </default>
      </default>
      <default class="pulley">
        <geom type="cylinder" material="steel"/>
      </default>
      <default class="handle">
        <joint type="slide" axis="1 0 0" damping="0" frictionloss="0"/>
        <geom type="capsule" material="grip"/>
      </default>
      <default class="strap">
        <site type="sphere" size="0.006" rgba="0.95 0.65 0.10 1" group="4"/>
        <tendon rgba="0.95 0.65 0.10 1" width="0.008"/>
      </default>

    </default>
  </default>

  <worldbody>
    <body name="device" childclass="flywheel">
      <!-- Static frame: a base rail and one upright behind the pulley holding the axle at
           z = 0.4 m (nothing in front of the wheel, so its marked face stays in view). -->
      <geom name="base" class="frame" type="box" pos="0.45 0.03 0.02" size="0.75 0.14 0.02"/>
      <geom name="upright" class="frame" type="box" pos="0 0.11 0.21" size="0.03 0.015 0.19"/>
      <geom name="axle" type="cylinder" material="steel" pos="0 0.05 0.4" zaxis="0 1 0" size="0.012 0.07"/>

      <body name="wheel" pos="0 0 0.4">
        <joint name="hinge" class="wheel"/>
        <!-- Explicit inertia of the rotating assembly (wheel + pulley) about the hinge
             (y) axis: I = 0.18 kg m², a 9 kg solid steel disk of radius 0.2 m (½MR²).
             The two transverse moments play no part in the dynamics (fixed axle). -->
        <inertial pos="0 0 0" mass="9" diaginertia="0.0907 0.18 0.0907"/>
        <geom name="wheel_disk" class="wheel" zaxis="0 1 0" size="0.2 0.015"/>
        <!-- The marker: a red radial bar on the camera-facing (−y) side pointing at
             θ = 0 along +x, and a white dot at the rim opposite to it. -->
        <geom name="marker_bar" class="marker" pos="0.1 -0.017 0" size="0.08 0.002 0.018"/>
        <geom name="marker_dot" class="marker" type="cylinder" material="marker_white"
              pos="-0.16 -0.017 0" zaxis="0 1 0" size="0.018 0.002"/>
        <geom name="hub" class="pulley" zaxis="0 1 0" size="0.03 0.025" pos="0 -0.01 0"/>
        <!-- The pulley (drum) the strap winds on, radius r = 0.12 m. -->
        <geom name="pulley_drum" class="pulley" zaxis="0 1 0" size="0.12 0.02" pos="0 0.06 0"/>
        <site name="pulley_rim" class="strap" pos="0 0.06 0.12"/>
      </body>

      <!-- Strap exit: the top of the pulley, where the strap leaves toward +x. -->
      <site name="strap_exit" class="strap" pos="0 0.06 0.52"/>

      <body name="handle" pos="0.6 0.06 0.52">
        <!-- The end stop: the handle cannot pass the housing, x ≥ 0, a native joint limit
             with time constant 10 ms, critically damped, and constant impedance 0.99
             (solimplimit d0 = dwidth = 0.99), so the limit's reference acceleration is
             −b·v − k·x with b = 2/(0.99·0.01) and k = 1/(0.99·0.01²) (models/README.md). -->
        <joint name="handle_slide" class="handle" limited="true" range="0 1000"
               solreflimit="0.01 1" solimplimit="0.99 0.99 0.001"/>
        <inertial pos="0 0 0" mass="0.2" diaginertia="2e-4 2e-4 2e-4"/>
        <geom name="handle_grip" class="handle" fromto="0.02 -0.09 0 0.02 0.09 0" size="0.016"/>
        <site name="strap_end" class="strap" pos="0 0 0"/>
      </body>
    </body>
  </worldbody>

  <tendon>
    <!-- Visual only: the strap drawn from the pulley to the handle (no force: the strap's
         force is the flywheel.strap plugin). -->
    <spatial name="strap_visual" class="strap">
      <site site="strap_exit"/>
      <site site="strap_end"/>
    </spatial>
  </tendon>

  <actuator>
    <!-- User torque on the axle, N m (rigid mode, the case the 1-DOF ODE describes). -->
    <plugin name="user_torque" plugin="flywheel.input" joint="hinge" gear="1" ctrlrange="-1000 1000">
      <config key="userdata" value="0"/>
    </plugin>
    <!-- User force on the handle, N (strap mode). -->
    <plugin name="user_force" plugin="flywheel.input" joint="handle_slide" gear="1"
            ctrlrange="-10000 10000">
      <config key="userdata" value="4"/>
      <config key="person" value="10"/>
      <config key="lock" value="32"/>
    </plugin>
  </actuator>

  <sensor>
    <jointpos name="wheel_angle" joint="hinge"/>
    <jointvel name="wheel_velocity" joint="hinge"/>
    <jointpos name="handle_position" joint="handle_slide"/>
    <jointvel name="handle_velocity" joint="handle_slide"/>
    <actuatorfrc name="user_torque" actuator="user_torque"/>
    <actuatorfrc name="user_force" actuator="user_force"/>
    <!-- The strap in the current state: T (N), s (m, negative: slack), ṡ (m/s), p (m), its
         lever arm on the wheel p′(θ) = dp/dθ (m, negative past the turnaround) and its
         torque on the wheel p′(θ)·T (N m). -->
    <plugin name="strap_tension" instance="strap"/>
    <plugin name="strap_stretch" instance="strap"/>
    <plugin name="strap_stretch_rate" instance="strap"/>
    <plugin name="strap_paid_out" instance="strap"/>
    <plugin name="strap_lever_arm" instance="strap"/>
    <plugin name="strap_torque" instance="strap"/>
    <plugin name="strap_unclipped_tension" instance="strap"/>
  </sensor>

  <keyframe>
    <key name="home" qpos="0 0" qvel="0 0" ctrl="0 0"/>
  </keyframe>
</mujoco>
