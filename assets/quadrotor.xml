<!--
  quavmj quadrotor: the paper's airframe (controllers/README.md §2) as an attachable dm_control part.

  * No <freejoint> here: quavmj.scene attaches copies of this part to the arena and adds the free
    joint to each attachment frame (dm_control.mjcf refuses a free joint inside an attached part).
  * The explicit <inertial> is the paper's m = 1.4 kg, J = diag(0.0211, 0.0219, 0.0366) kg m^2 with
    the COM at the body origin, so the free joint's qpos is the COM position and xfrc_applied (which
    MuJoCo applies at the COM) acts at the point the model of eq. (1) assumes. Every geom is massless
    (mass="0") and collides with nothing (contype/conaffinity 0): geometry is for looks only.
  * Dimensions are those of a typical 1.4 kg, 450 mm-class X frame: arms of 0.225 m, 10" rotors.
-->
<mujoco model="quadrotor">
  <compiler angle="radian" inertiafromgeom="false"/>

  <default>
    <default class="visual">
      <geom contype="0" conaffinity="0" mass="0" group="1"/>
    </default>
  </default>

  <asset>
    <material name="frame" rgba="0.15 0.15 0.17 1"/>
    <material name="arm" rgba="0.25 0.25 0.28 1"/>
    <material name="rotor_front" rgba="0.85 0.25 0.2 0.55"/>
    <material name="rotor_back" rgba="0.2 0.45 0.85 0.55"/>
  </asset>

  <worldbody>
    <body name="core">
      <inertial pos="0 0 0" mass="1.4" diaginertia="0.0211 0.0219 0.0366"/>
      <site name="com" pos="0 0 0" size="0.01" rgba="1 1 0 1" group="3"/>

      <!-- central frame (flight controller + battery) -->
      <geom name="frame" class="visual" type="box" size="0.07 0.05 0.025" material="frame"/>
      <!-- four arms in X configuration, 0.225 m from the centre to each motor -->
      <geom name="arm_fl" class="visual" type="capsule" fromto="0 0 0  0.159  0.159 0" size="0.008" material="arm"/>
      <geom name="arm_fr" class="visual" type="capsule" fromto="0 0 0  0.159 -0.159 0" size="0.008" material="arm"/>
      <geom name="arm_bl" class="visual" type="capsule" fromto="0 0 0 -0.159  0.159 0" size="0.008" material="arm"/>
      <geom name="arm_br" class="visual" type="capsule" fromto="0 0 0 -0.159 -0.159 0" size="0.008" material="arm"/>
      <!-- rotor discs (10-inch props), front pair red, back pair blue -->
      <geom name="rotor_fl" class="visual" type="cylinder" pos=" 0.159  0.159 0.02" size="0.127 0.003" material="rotor_front"/>
      <geom name="rotor_fr" class="visual" type="cylinder" pos=" 0.159 -0.159 0.02" size="0.127 0.003" material="rotor_front"/>
      <geom name="rotor_bl" class="visual" type="cylinder" pos="-0.159  0.159 0.02" size="0.127 0.003" material="rotor_back"/>
      <geom name="rotor_br" class="visual" type="cylinder" pos="-0.159 -0.159 0.02" size="0.127 0.003" material="rotor_back"/>
    </body>
  </worldbody>

  <!--
    Actuators: collective thrust along body +z and three body torques, all on the COM site (controllers/README.md §2).
    The site gear is expressed in the site frame = body frame, so thrust rotates with the body over
    the RK4 stages exactly as eq. (1) assumes. The ctrlrange values are the defaults of
    quavmj.scene.SceneConfig (thrust_max, torque_max), which overrides them per agent:

    * thrust 0 .. 48 N: thrust-to-weight 48 / (1.4 * 9.8) = 3.5, the usual 3-4 of an agile 1.4 kg
      quad (four rotors of 12 N). The paper scenario hovers at 13.7 N.
    * tau_x, tau_y, tau_z +-100 N m: NOT a rotor limit. Four 12 N rotors on 0.225 m arms give at most
      2 * 12 * 0.159 = 3.8 N m of roll/pitch and rotor drag ~0.5 N m of yaw. The limit is set well
      above what the paper scenario needs: its controller commands up to
      32 / 53 / 18 N m (roll / pitch / yaw) during the first 0.3 s (measured: `quavmj run paper` with
      unlimited torque; after 5 s the torques stay below 0.8 N m). With a physical +-5 N m the
      paper scenario saturates and breaks its attitude constraints (roll margin -0.31 rad, rate
      margin -10 rad/s); +-20 N m still saturates briefly but holds them. The strong attitude
      disturbance alone needs 100 rad/s^2 * 0.0366 = 3.7 N m about z on top of the controller.
      For a realistic airframe, set SceneConfig.torque_max (e.g. 4, 4, 0.5).

    MuJoCo clamps ctrl to ctrlrange internally; quavmj.actuation clips first and reports it, so
    saturation is never silent.
  -->
  <actuator>
    <motor name="thrust" site="com" gear="0 0 1 0 0 0" ctrlrange="0 48"/>
    <motor name="tau_x" site="com" gear="0 0 0 1 0 0" ctrlrange="-100 100"/>
    <motor name="tau_y" site="com" gear="0 0 0 0 1 0" ctrlrange="-100 100"/>
    <motor name="tau_z" site="com" gear="0 0 0 0 0 1" ctrlrange="-100 100"/>
  </actuator>

  <!-- IMU on the COM site (site frame = body frame). Removed by quavmj.scene unless asked for:
       the accelerometer forces an extra acceleration pass on every step. -->
  <sensor>
    <gyro name="gyro" site="com"/>
    <accelerometer name="accelerometer" site="com"/>
    <framequat name="quat" objtype="site" objname="com"/>
  </sensor>
</mujoco>
