<!-- A user-style spacecraft that no preset produces: a bus with two solar arrays and six
     reaction wheels in a pyramid (30 deg elevation, 60 deg apart in azimuth) on a wheel deck.

     The truth is this file as MuJoCo compiles it:
     * each wheel's zaxis is its design axis tilted by 1.2 to 3 deg (mounting misalignment),
       and the deck itself sits 0.6 deg / 0.4 deg off the bus axes;
     * the wheels' spin inertias differ by a few percent (0.98e-3 to 1.03e-3 kg m^2);
     * the solar arrays and the deck are bodies without joints: fixed to the bus, in J.
     The scenario pyramid_case3.toml starts the estimator from the design axes.

     Conventions (docs/truth-model.md): the bus is the body with the free joint, the wheels are
     the hinges in file order, each driven by one motor (torque = gear x ctrl; here ctrl is in
     mN m). No gravity, no contacts. -->
<mujoco model="pyramid_spacecraft">
  <compiler angle="degree" inertiafromgeom="false"/>
  <option timestep="0.01" integrator="RK4" gravity="0 0 0">
    <flag contact="disable"/>
  </option>

  <default>
    <geom contype="0" conaffinity="0"/>
    <joint type="hinge" axis="0 0 1"/>
    <motor gear="0.001" ctrlrange="-100 100"/>
  </default>

  <worldbody>
    <body name="bus" pos="0 0 0">
      <freejoint name="bus_free"/>
      <!-- 80 kg box 1.0 x 0.8 x 0.6 m; its centre of mass a little off the geometric centre -->
      <inertial pos="0.02 -0.01 0.03" mass="80" diaginertia="6.6667 9.0667 10.9333"/>
      <geom type="box" size="0.5 0.4 0.3" rgba="0.75 0.75 0.8 1"/>
      <site name="imu"/>

      <body name="solar_array_plus_y" pos="0 1.2 0">
        <inertial pos="0 0 0" mass="8" diaginertia="1.5006 0.4273 1.9267"/>
        <geom type="box" size="0.4 0.75 0.015" rgba="0.1 0.2 0.6 1"/>
      </body>
      <!-- the -y array is canted 5 deg about its long axis -->
      <body name="solar_array_minus_y" pos="0 -1.2 0" euler="0 5 0">
        <inertial pos="0 0 0" mass="8" diaginertia="1.5006 0.4273 1.9267"/>
        <geom type="box" size="0.4 0.75 0.015" rgba="0.1 0.2 0.6 1"/>
      </body>

      <body name="wheel_deck" pos="0 0 -0.2" euler="0.6 -0.4 0">
        <inertial pos="0 0 0" mass="3" diaginertia="0.1 0.1 0.19"/>
        <geom type="cylinder" size="0.4 0.01" rgba="0.5 0.5 0.5 1"/>
        <body name="rw1" pos="0.35 0 0" zaxis="0.877829 0.024692 0.478337">
          <inertial pos="0 0 0" mass="1.0" diaginertia="0.0006 0.0006 0.00100"/>
          <joint name="rw1"/>
          <geom type="cylinder" size="0.08 0.02" rgba="0.2 0.4 0.9 1"/>
        </body>
        <body name="rw2" pos="0.175 0.3031 0" zaxis="0.447065 0.755663 0.47865">
          <inertial pos="0 0 0" mass="1.0" diaginertia="0.0006 0.0006 0.00102"/>
          <joint name="rw2"/>
          <geom type="cylinder" size="0.08 0.02" rgba="0.2 0.4 0.9 1"/>
        </body>
        <body name="rw3" pos="-0.175 0.3031 0" zaxis="-0.385857 0.772248 0.504725">
          <inertial pos="0 0 0" mass="1.0" diaginertia="0.0006 0.0006 0.00098"/>
          <joint name="rw3"/>
          <geom type="cylinder" size="0.08 0.02" rgba="0.2 0.4 0.9 1"/>
        </body>
        <body name="rw4" pos="-0.35 0 0" zaxis="-0.868585 -0.043091 0.493663">
          <inertial pos="0 0 0" mass="1.0" diaginertia="0.0006 0.0006 0.00101"/>
          <joint name="rw4"/>
          <geom type="cylinder" size="0.08 0.02" rgba="0.2 0.4 0.9 1"/>
        </body>
        <body name="rw5" pos="-0.175 -0.3031 0" zaxis="-0.450865 -0.746263 0.489706">
          <inertial pos="0 0 0" mass="1.0" diaginertia="0.0006 0.0006 0.00099"/>
          <joint name="rw5"/>
          <geom type="cylinder" size="0.08 0.02" rgba="0.2 0.4 0.9 1"/>
        </body>
        <body name="rw6" pos="0.175 -0.3031 0" zaxis="0.457382 -0.724659 0.515432">
          <inertial pos="0 0 0" mass="1.0" diaginertia="0.0006 0.0006 0.00103"/>
          <joint name="rw6"/>
          <geom type="cylinder" size="0.08 0.02" rgba="0.2 0.4 0.9 1"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="rw1_motor" joint="rw1"/>
    <motor name="rw2_motor" joint="rw2"/>
    <motor name="rw3_motor" joint="rw3"/>
    <motor name="rw4_motor" joint="rw4"/>
    <motor name="rw5_motor" joint="rw5"/>
    <motor name="rw6_motor" joint="rw6"/>
  </actuator>

  <sensor>
    <gyro name="gyro" site="imu"/>
  </sensor>
</mujoco>
