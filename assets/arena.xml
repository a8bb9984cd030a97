<!--
  quavmj arena: options, lights, a floor for looks and a camera; quavmj.scene attaches N quadrotors.

  * option: 1 ms RK4 with g = 9.8 (controllers/README.md §2): RK4 reproduces eq. (1) to ~1e-9 m (controllers/README.md §14).
    density = viscosity = 0: no fluid drag by default, as in the paper (SceneConfig.fluid switches
    MuJoCo's fluid model on).
  * The floor sits 20 m below the formation's start and has contype/conaffinity 0, and contacts are
    disabled altogether: the flight is contact-free like eq. (1).
-->
<mujoco model="arena">
  <option timestep="0.001" gravity="0 0 -9.8" integrator="RK4" density="0" viscosity="0">
    <!-- Nothing in the scene may touch (every geom has contype/conaffinity 0), but MuJoCo's
         collision pass still visits every geom: disabling contacts saves ~5-10 % of the RK4 step
         (measured interleaved, wrench mode: N = 4 20.5 -> 18.4 us, N = 64 209 -> 192 us, median
         of 6 under load). Remove the flag for a scene with contacts. -->
    <flag contact="disable"/>
  </option>

  <visual>
    <quality shadowsize="1024" offsamples="0"/>
    <global offwidth="1280" offheight="720"/>
    <headlight ambient="0.3 0.3 0.3" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" width="512" height="512"
             rgb1="0.32 0.36 0.40" rgb2="0.26 0.30 0.34"/>
    <material name="grid" texture="grid" texrepeat="20 20" reflectance="0.1"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.7 0.9" rgb2="0.1 0.15 0.25"
             width="256" height="256"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 30" dir="0 0 -1" directional="true" castshadow="true"
           diffuse="0.7 0.7 0.7"/>
    <light name="fill" pos="6 -6 10" dir="-0.5 0.5 -0.7" diffuse="0.3 0.3 0.3" castshadow="false"/>
    <geom name="floor" type="plane" pos="0 0 -20" size="60 60 0.1" material="grid"
          contype="0" conaffinity="0"/>
    <!-- frames a ~6 m formation (the paper's offsets span 4 x 4 m) from 45 deg, 10 m away -->
    <camera name="formation" mode="fixed" pos="7 -7 6" xyaxes="0.707 0.707 0 -0.38 0.38 0.845" fovy="50"/>
    <!-- follows the formation's centre of mass -->
    <camera name="track" mode="trackcom" pos="7 -7 6" xyaxes="0.707 0.707 0 -0.38 0.38 0.845" fovy="50"/>
  </worldbody>
</mujoco>
