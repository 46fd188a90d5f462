<mujoco model="spacecraft_paper">
  <!--Spacecraft 'paper': Weiss, Leve, Kolmanovsky, Jah (2015), Section 4. J = diag(10, 20, 60) kg m^2 violates the triangle inequality (10 + 20 < 60): no rigid body has it. It is simulated exactly anyway, by writing the bus inertia into the compiled MuJoCo model.
     Written by `testbed export-model paper FILE.xml` at full precision.
     Bus: the body with the free joint. Wheels: the hinges, in order, each driven by one motor.
     The bus <inertial> below is a PLACEHOLDER: this J violates the triangle inequality,
     which MuJoCo's compiler refuses and no rigid body has. Loaded in plain MuJoCo, the model has
     the placeholder: a locked inertia of about diag(30, 30, 30) kg m^2 (diagonal 29.99, 30.03, 29.98),
     not diag(10, 20, 60).
     The exact bus principal moments and frame (iquat) are in <numeric name="exact_bus_inertia">.
     The testbed applies them itself (a scenario's [spacecraft] mjcf, or the mjcf option of testbed run).
     In plain MuJoCo, one line of Python:
     import mujoco; m = mujoco.MjModel.from_xml_path("FILE.xml"); d = m.numeric("exact_bus_inertia").data; b = m.body("bus"); b.inertia[:], b.iquat[:] = d[:3], d[3:]; mujoco.mj_setConst(m, mujoco.MjData(m))
     Without that line, plain MuJoCo simulates the placeholder.-->
  <compiler angle="radian" inertiafromgeom="false"/>

  <option timestep="0.01" gravity="0 0 0" integrator="RK4">
    <flag contact="disable"/>
  </option>

  <worldbody>
    <body name="bus">
      <inertial pos="-0.0053045751845579745 -0.0004916912306923507 -0.006363948790478747" quat="0.9999994646912341 -5.672934054355269e-05 0.0005234546260440961 -0.0008907268277915483" mass="100" diaginertia="29.752474658509144 29.752474658509144 29.752474658509144"/>
      <freejoint name="bus_free"/>
      <geom size="0.7231362193999554 0.6112383003148464 0.00012247448713915892" type="box" contype="0" conaffinity="0" rgba="0.7 0.7 0.75 0.4"/>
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

  <custom>
    <numeric name="exact_bus_inertia" size="7" data="9.766979200559685 19.72122800297823 59.76921677198951 0.9999994646912341 -5.672934054355269e-05 0.0005234546260440961 -0.0008907268277915483"/>
  </custom>
</mujoco>
