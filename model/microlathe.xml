<!--
  PZT step-feed micro-lathe (Castillo-Castaneda and Okazaki, Meccanica 44 (2009) 457-464).

  SI units throughout (m, kg, s, N, rad). World frame: Z up (gravity), the lathe's x axis (cross
  slide, radial) along world X, the lathe's z axis (spindle axis, longitudinal) along world Y.
  Every number is derived in model/README.md; "[paper]" marks a number quoted from the paper.

  Two stacked micro-sliders, each: a main slide held between countering guide-ways by friction
  (slide-joint frictionloss = 2 mu P: two faces, preload P), a clamping stage whose guide friction
  is switched by the clamp PZT (the simulator writes the clamping joint's frictionloss at the
  cycle's phase boundaries), and a feed PZT: a stiff position actuator on a fixed tendon
  (main minus clamping stage), driven by a slew-limited amplifier (an integrator actuator: control = extension rate).

  No geom collides (contype=conaffinity=0): the guides act through joint friction. Measured
  while the model was built (dt = 1e-5 s): with solreffriction = 2 dt, solimpfriction 0.9999 and
  one noslip iteration a held slide creeps below 1e-7 nm/s and a sliding one feels exactly its
  frictionloss; `microlathe hold --json` gives 0.0 nm drift over 1 s (model/README.md).
-->
<mujoco model="microlathe">
  <compiler angle="radian" autolimits="true"/>

  <!-- Design values the simulator reads (model/README.md derives each). The joint frictionloss and
       actuator numbers below are computed from these; tests check that they agree. -->
  <custom>
    <numeric name="guide_friction" data="0.20"/>          <!-- steel on steel, lubricated -->
    <numeric name="guide_preload_n" data="3.0"/>          <!-- [paper] thrust force about 3 N -->
    <numeric name="guide_faces" data="2"/>                <!-- countering guide-ways: two faces -->
    <numeric name="clamp_force_n" data="10.0"/>           <!-- clamp PZT normal force, engaged -->
    <numeric name="clamp_release_force_n" data="0.1"/>    <!-- residual spring contact, released -->
    <!-- guide contacts below gross sliding (model/README.md, "Friction at the nanometre scale"):
         pre-sliding distance at breakaway (Rabinowicz 1951: ~1e-4 cm for metals; Maxwell-slip
         pads added at load), breakaway over kinetic friction and Stribeck velocity (LuGre
         paper, Canudas de Wit et al. 1995; simulated by the run setting friction=stribeck) -->
    <numeric name="guide_presliding_m" data="0.5e-6"/>
    <numeric name="guide_static_ratio" data="1.3"/>
    <numeric name="guide_stribeck_velocity_m_s" data="1.0e-3"/>
    <numeric name="pzt_stroke_m" data="2.604e-6"/>         <!-- full-step swing: calibrated, README -->
    <numeric name="pzt_range_m" data="6.5e-6"/>           <!-- PICMA P-882.11 nominal travel -->
    <numeric name="feed_limit_m_s" data="4e-4"/>          <!-- the drive's top speed [paper: 0.4 mm/s] -->
    <numeric name="command_pulse_m" data="1e-7"/>         <!-- a command pulse [paper: 0.1 um] -->
    <numeric name="pzt_hysteresis_ratio" data="0.12"/>    <!-- open-loop hysteresis, 10-15 % -->
    <numeric name="encoder_resolution_m" data="62.5e-9"/> <!-- [paper] -->
    <numeric name="cycle_hz" data="200"/>                 <!-- [paper] step-feed cycle -->
    <numeric name="spindle_voltage_v" data="6.0"/>        <!-- motor nominal voltage -->
    <!-- the drive electronics: servo command u to PZT moves (calibrated, see README) -->
    <numeric name="drive_command_gain_um" data="1.32"/>   <!-- commanded move per unit u, x -->
    <numeric name="drive_command_gain_z_um" data="1.41"/> <!-- the same, z -->
    <numeric name="drive_command_latency_s" data="1.35e-3"/> <!-- encoder sample to cycle start -->
    <numeric name="drive_fine_threshold_um" data="0.4"/>  <!-- below: feed PZT alone -->
    <!-- stepping (model/README.md, "Timestep and solver"): phase j of the drive cycle is
         stepped at stride j x the timestep; the release (phase 0), where the clamping stage's
         elements change state many times a cycle, at 2.5 us, the other three at 5 us -->
    <numeric name="sim_phase_strides" data="1 2 2 2"/>
  </custom>

  <!-- the `default` preset (model/README.md, "Timestep and solver"): the pre-sliding elements'
       (elasto-plastic tendons added at load) stick/slip transitions at 2.5 us with semi-implicit
       Euler (explicit PZT damping; the implicit integrators over-damp the clamping stage's
       15 kHz mode); rigid contacts (guide.presliding_um=0) are stepped with implicitfast,
       their friction rows following the timestep (solreffriction 2 dt) -->
  <option timestep="2.5e-6" integrator="Euler" iterations="1" noslip_iterations="1" cone="elliptic">
    <flag contact="disable" refsafe="disable"/>
  </option>

  <default>
    <geom contype="0" conaffinity="0" group="1"/>
    <default class="steel">
      <geom rgba="0.62 0.64 0.68 1"/>
    </default>
    <default class="alu">
      <geom rgba="0.78 0.80 0.84 1"/>
    </default>
    <default class="pzt">
      <geom rgba="0.85 0.55 0.15 1"/>
    </default>
    <default class="brass">
      <geom rgba="0.80 0.65 0.25 1"/>
    </default>
    <default class="guide">
      <geom rgba="0.35 0.37 0.42 1"/>
    </default>
    <!-- main slide: 2 mu P = 2 x 0.20 x 3 N = 1.2 N; friction time constant 2 dt, noslip. -->
    <default class="main_slide">
      <joint type="slide" frictionloss="1.2" solreffriction="5e-6 1" solimpfriction="0.9999 0.9999 0.001"
             range="-2.5e-3 2.5e-3" limited="false"/>
    </default>
    <!-- clamping stage: engaged 2 mu Fc = 2 x 0.20 x 10 N = 4 N (released: 2 x 0.20 x 0.1 N). -->
    <default class="clamp_stage">
      <joint type="slide" frictionloss="4.0" solreffriction="5e-6 1" solimpfriction="0.9999 0.9999 0.001"
             limited="false"/>
    </default>
    <!-- feed PZT: effective stiffness 1e7 N/m, internal damping 100 N s/m; a slew-rate limited
         (current-limited) amplifier: the activation is the commanded extension (m), ctrl its rate
         (m/s), set by the simulator at the cycle's phase boundaries; range 6.5 um (P-882.11). -->
    <default class="feed_pzt">
      <general dyntype="integrator" gainprm="1e7" biastype="affine" biasprm="0 -1e7 -100" ctrlrange="-0.02 0.02" actlimited="true" actrange="-3.25e-6 3.25e-6"/>
    </default>
  </default>

  <worldbody>
    <light name="key" pos="0.05 -0.06 0.12" dir="-0.4 0.5 -0.8"/>
    <!-- base: 32.0 x 25.0 mm footprint [paper], 4 mm plate, guides, tool post. -->
    <body name="base">
      <geom name="base_plate" class="steel" type="box" size="0.0125 0.016 0.002" pos="0 0 0.002" mass="0.0367"/>
      <geom name="x_guide_front" class="guide" type="box" size="0.0125 0.0012 0.0015" pos="0 -0.0088 0.0055" mass="0.0045"/>
      <geom name="x_guide_back" class="guide" type="box" size="0.0125 0.0012 0.0015" pos="0 0.0088 0.0055" mass="0.0045"/>
      <geom name="x_encoder_scale" class="guide" type="box" size="0.008 0.0004 0.0008" pos="0.002 -0.0104 0.0048" mass="0.0004" rgba="0.2 0.5 0.2 1"/>
      <!-- the tool post on its own compliance: one radial (world X) mode of the tool-workpiece
           loop, 1 N/um and about 1.7 kHz with the post's 9.1 g, 5 % damping (model/README.md,
           "Error sources"); only `microlathe machine` loads it (the thrust force's reaction) -->
      <body name="tool_holder">
        <joint name="tool_post" type="slide" axis="1 0 0" stiffness="1.0e6" damping="9.5"/>
        <geom name="tool_post" class="steel" type="box" size="0.0035 0.0020 0.01325" pos="0.009 0.0140 0.01725" mass="0.0090"/>
        <!-- tool shank and diamond at spindle height, 0.1 mm beyond the workpiece's free end; the
             diamond's face 5 um off the 2 mm workpiece's surface (the start pose of a cut) -->
        <geom name="tool_shank" class="steel" type="box" size="0.00145 0.0005 0.0005" pos="0.00405 0.0151 0.0204" mass="0.0001"/>
        <geom name="diamond_tool" type="box" size="0.00015 0.00015 0.00015" pos="0.002355 0.0151 0.0204" mass="0.00001" rgba="0.85 0.95 1.0 1"/>
      </body>

      <!-- lower slider: lathe x axis (world X). -->
      <body name="x_clamp" pos="-0.0112 0 0.0055">
        <joint name="x_clamp" class="clamp_stage" axis="1 0 0"/>
        <geom name="x_clamp_stage" class="steel" type="box" size="0.0012 0.0075 0.0015" mass="0.0018"/>
        <geom name="x_clamp_pzt" class="pzt" type="box" size="0.0010 0.0015 0.0010" pos="0 -0.0062 0" mass="0.0002"/>
        <geom name="x_feed_pzt" class="pzt" type="box" size="0.0045 0.0010 0.0015" pos="0.0057 0 0" mass="0.0004"/>
      </body>
      <body name="x_main" pos="0.0012 0 0.0070">
        <joint name="x_main" class="main_slide" axis="1 0 0"/>
        <geom name="x_main_slide" class="steel" type="box" size="0.0105 0.0075 0.0015" mass="0.0150"/>
        <geom name="z_guide_left" class="guide" type="box" size="0.0012 0.0115 0.0015" pos="-0.0088 0 0.003" mass="0.0020"/>
        <geom name="z_guide_right" class="guide" type="box" size="0.0012 0.0115 0.0015" pos="0.0088 0 0.003" mass="0.0020"/>

        <!-- upper slider: lathe z axis (world Y, the spindle axis). -->
        <body name="z_clamp" pos="0 -0.0104 0.003">
          <joint name="z_clamp" class="clamp_stage" axis="0 1 0"/>
          <geom name="z_clamp_stage" class="steel" type="box" size="0.0075 0.0010 0.0015" mass="0.0012"/>
          <geom name="z_clamp_pzt" class="pzt" type="box" size="0.0015 0.0010 0.0010" pos="0.0062 0 0" mass="0.0002"/>
          <geom name="z_feed_pzt" class="pzt" type="box" size="0.0010 0.0045 0.0015" pos="0 0.0055 0" mass="0.0004"/>
        </body>
        <body name="z_main" pos="0 0.0010 0.0030">
          <joint name="z_main" class="main_slide" axis="0 1 0"/>
          <geom name="z_main_slide" class="alu" type="box" size="0.0075 0.0090 0.0015" mass="0.0080"/>
          <geom name="motor_bracket" class="alu" type="box" size="0.0050 0.0060 0.0012" pos="0 -0.0020 0.0027" mass="0.0030"/>
          <!-- 1.2 W coreless d.c. motor, 13 mm class housing [paper: 1.2 W, 15,000 rpm]. -->
          <geom name="motor_housing" type="cylinder" size="0.0065 0.0080" pos="0 -0.0020 0.0104" euler="1.5708 0 0" mass="0.0070" rgba="0.15 0.15 0.17 1"/>
          <body name="spindle" pos="0 0.0060 0.0104">
            <!-- rotor: 3 g, 8 mm diameter coreless bell inside the housing (hidden, group 3); its
                 winding/commutator inertia beyond the geom as armature: J total = 5.0e-8 kg m^2. -->
            <joint name="spindle" type="hinge" axis="0 1 0" armature="2.54e-8" damping="0"/>
            <geom name="rotor" type="cylinder" size="0.0040 0.0065" pos="0 -0.0080 0" euler="1.5708 0 0" mass="0.0030" group="3" rgba="0.7 0.4 0.2 1"/>
            <geom name="chuck" class="steel" type="cylinder" size="0.0025 0.0015" pos="0 0.0015 0" euler="1.5708 0 0" mass="0.0004"/>
            <geom name="chuck_jaw" class="steel" type="box" size="0.0006 0.0004 0.0029" pos="0 0.0020 0" mass="0.00003"/>
            <!-- brass workpiece, 2 mm diameter [paper], 5 mm stick-out. -->
            <geom name="workpiece" class="brass" type="cylinder" size="0.0010 0.0025" pos="0 0.0055 0" euler="1.5708 0 0" mass="0.000134"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <tendon>
    <!-- feed PZT elongation: main slide relative to its clamping stage. -->
    <fixed name="x_feed">
      <joint joint="x_main" coef="1"/>
      <joint joint="x_clamp" coef="-1"/>
    </fixed>
    <fixed name="z_feed">
      <joint joint="z_main" coef="1"/>
      <joint joint="z_clamp" coef="-1"/>
    </fixed>
  </tendon>

  <actuator>
    <general name="x_feed_pzt" class="feed_pzt" tendon="x_feed"/>
    <general name="z_feed_pzt" class="feed_pzt" tendon="z_feed"/>
    <!-- d.c. motor: torque = (Kt/R) V - (Kt Ke/R) w; Kt = Ke = 3.820e-3 N m/A, R = 7.5 ohm. -->
    <general name="spindle_motor" joint="spindle" ctrlrange="-6 6" gainprm="5.093e-4" biastype="affine" biasprm="0 0 -1.9454e-6"/>
  </actuator>

  <sensor>
    <jointvel name="spindle_speed" joint="spindle"/>
  </sensor>
</mujoco>
