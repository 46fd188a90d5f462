<mujoco model="spacecraft_realizable">
  <!--Spacecraft 'realizable': Paper's wheel axes on a bus whose inertia diag(30, 40, 60) kg m^2 a rigid body can have.
     Written by `testbed export-model realizable FILE.xml` at full precision.
     Bus: the body with the free joint. Wheels: the hinges, in order, each driven by one motor.-->
  <compiler angle="radian" inertiafromgeom="false"/>

  <option timestep="0.01" gravity="0 0 0" integrator="RK4">
    <flag contact="disable"/>
  </option>

  <worldbody>
    <body name="bus">
      <inertial pos="-0.0053045751845579745 -0.0004916912306923507 -0.006363948790478747" quat="0.999999216516135 -0.00011347679797535208 0.0008724141592257029 -0.0008904963038177414" mass="100" diaginertia="29.76694267481867 39.72122748019435 59.76925382051442"/>
      <freejoint name="bus_free"/>
      <geom size="0.7231365982262106 0.6112383067294953 0.2699849486707352" type="box" contype="0" conaffinity="0" rgba="0.7 0.7 0.75 0.4"/>
      <site name="imu"/>
      <body name="wheel1" pos="0.21111141550678647 0.020790139398352 0.21213142234595525" quat="0.9238789804820716 -0.03750516362273606 0.38084247678671523 0">
        <inertial pos="0 0 0" mass="1" diaginertia="0.0006 0.0006 0.001"/>
        <joint name="wheel1_hinge"/>
        <geom size="0.08 0.02" type="cylinder" contype="0" conaffinity="0" rgba="0.2 0.4 0.9 1"/>
      </body>
      <body name="wheel2" pos="0.020790139398352 0.21111141550678647 0.21213142234595525" quat="0.9238789804820716 -0.38084247678671523 0.03750516362273606 0">
        <inertial pos="0 0 0" mass="1" diaginertia="0.0006 0.0006 0.001"/>
        <joint name="wheel2_hinge"/>
        <geom size="0.08 0.02" type="cylinder" contype="0" conaffinity="0" rgba="0.2 0.4 0.9 1"/>
      </body>
      <body name="wheel3" pos="0.298555963550659 0.029399602520060877 0" quat="0.7071067811865476 -0.06929552768708051 0.7037031546345156 0">
        <inertial pos="0 0 0" mass="1" diaginertia="0.0006 0.0006 0.001"/>
        <joint name="wheel3_hinge"/>
        <geom size="0.08 0.02" type="cylinder" contype="0" conaffinity="0" rgba="0.2 0.4 0.9 1"/>
      </body>
      <body name="wheel4" pos="0 -0.21213203435596426 0.21213203435596426" quat="0.9238795325112867 0.3826834323650898 0 -0">
        <inertial pos="0 0 0" mass="1" diaginertia="0.0006 0.0006 0.001"/>
        <joint name="wheel4_hinge"/>
        <geom size="0.08 0.02" type="cylinder" contype="0" conaffinity="0" rgba="0.2 0.4 0.9 1"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <general name="wheel1_motor" joint="wheel1_hinge"/>
    <general name="wheel2_motor" joint="wheel2_hinge"/>
    <general name="wheel3_motor" joint="wheel3_hinge"/>
    <general name="wheel4_motor" joint="wheel4_hinge"/>
  </actuator>

  <sensor>
    <jointvel joint="wheel1_hinge" name="wheel1_rate"/>
    <jointvel joint="wheel2_hinge" name="wheel2_rate"/>
    <jointvel joint="wheel3_hinge" name="wheel3_rate"/>
    <jointvel joint="wheel4_hinge" name="wheel4_rate"/>
    <gyro site="imu" name="omega_BN_B"/>
    <framequat objtype="body" objname="bus" name="q_BN"/>
    <subtreeangmom body="bus" name="H_N"/>
  </sensor>
</mujoco>
