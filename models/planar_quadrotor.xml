<!--
  Planar (longitudinal) quadrotor of Elgohary et al.: a rigid body that moves in the world x-z plane.
  World x = north (p_n), world z = up (h). The pitch hinge turns about -y so that positive theta is nose-up,
  as in the paper's Beard & McLain body frame (x forward, z down).

  The whole vehicle is one body whose inertial element holds the paper's figures (m = 1.5 kg, J_y = 0.057 kg m^2)
  at the joint origin, so the joint-space mass matrix is diag(m, m, J_y) and MuJoCo integrates exactly the rigid
  body that the analytic model describes. Geometry is visual only (contype = conaffinity = 0, no mass).
  Two rotors, front and rear, push along the body z axis (up in this frame); quadsim.sim mixes (F, tau) into them.
  Thrust limits and the optional first-order motor lag are set from the configuration through MjSpec.

  The IMU: the site "imu" at the centre of mass, its frame the paper's body frame (x forward, y right, z down: the
  body frame turned 180 degrees about x), carries MuJoCo's accelerometer (specific force, m/s^2) and gyro (rad/s),
  so that [f_x, f_z] = accelerometer[0, 2] and q = gyro[1]. Hovering level, the accelerometer reads f_z = -g.
  quadsim.world.truth.TruthWorld.imu reads them; they do not change the dynamics.
-->
<mujoco model="planar_quadrotor">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="0.001" integrator="RK4" gravity="0 0 -9.81"/>

  <visual>
    <global offwidth="1280" offheight="720"/>
  </visual>

  <default>
    <geom contype="0" conaffinity="0" mass="0"/>
    <joint damping="0" armature="0" limited="false"/>
    <motor ctrllimited="true" ctrlrange="0 15"/>
  </default>

  <asset>
    <material name="frame" rgba="0.15 0.15 0.18 1"/>
    <material name="front" rgba="0.85 0.25 0.2 0.6"/>
    <material name="rear" rgba="0.2 0.45 0.85 0.6"/>
    <material name="ground" rgba="0.35 0.45 0.35 1"/>
  </asset>

  <worldbody>
    <light pos="0 0 30" dir="0 0 -1" directional="true"/>
    <geom name="ground" type="plane" size="50 50 0.1" material="ground"/>
    <body name="quadrotor" pos="0 0 0">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="z" type="slide" axis="0 0 1"/>
      <joint name="pitch" type="hinge" axis="0 -1 0"/>
      <inertial pos="0 0 0" mass="1.5" diaginertia="0.03 0.057 0.08"/>
      <geom name="hub" type="box" size="0.06 0.06 0.025" material="frame"/>
      <geom name="arm" type="capsule" fromto="-0.2 0 0 0.2 0 0" size="0.012" material="frame"/>
      <geom name="front_rotor" type="cylinder" pos="0.2 0 0.03" size="0.09 0.004" material="front"/>
      <geom name="rear_rotor" type="cylinder" pos="-0.2 0 0.03" size="0.09 0.004" material="rear"/>
      <site name="front_rotor" pos="0.2 0 0"/>
      <site name="rear_rotor" pos="-0.2 0 0"/>
      <site name="imu" pos="0 0 0" quat="0 1 0 0"/>
    </body>
  </worldbody>

  <actuator>
    <motor name="front_rotor" site="front_rotor" gear="0 0 1 0 0 0"/>
    <motor name="rear_rotor" site="rear_rotor" gear="0 0 1 0 0 0"/>
  </actuator>

  <sensor>
    <accelerometer name="imu_accelerometer" site="imu"/>
    <gyro name="imu_gyro" site="imu"/>
  </sensor>
</mujoco>
