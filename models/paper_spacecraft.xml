<mujoco model="spacecraft_paper">
<!-- The bus <inertial> below is a placeholder: the configured inertia violates the
     triangle inequality, which MuJoCo's compiler refuses. testbed.physics.mjcf.load_model_file
     writes the exact principal moments [ 9.766979200559685 19.72122800297823  59.76921677198951 ]
     into model.body_inertia after compiling. Weiss, Leve, Kolmanovsky, Jah (2015), Section 4. J = diag(10, 20, 60) kg m^2 violates the triangle inequality (10 + 20 < 60): no rigid body has it. It is simulated exactly anyway, by writing the bus inertia into the compiled MuJoCo model. -->
  <compiler angle="radian" inertiafromgeom="false"/>

  <option timestep="0.01" gravity="0 0 0" integrator="RK4">
    <flag contact="disable"/>
  </option>

  <worldbody>
    <body name="bus">
      <inertial pos="-0.00530458 -0.000491691 -0.00636395" quat="0.999999 -5.67293e-05 0.000523455 -0.000890727" mass="100" diaginertia="29.7525 29.7525 29.7525"/>
      <joint name="bus_free" type="free"/>
      <geom size="0.723136 0.611238 0.000122474" type="box" contype="0" conaffinity="0" rgba="0.7 0.7 0.75 0.4"/>
      <site name="imu"/>
      <body name="wheel1" pos="0.211111 0.0207901 0.212131" quat="0.923879 -0.0375052 0.380842 0">
        <inertial pos="0 0 0" mass="1" diaginertia="0.0006 0.0006 0.001"/>
        <joint name="wheel1_hinge"/>
        <geom size="0.08 0.02" type="cylinder" contype="0" conaffinity="0" rgba="0.2 0.4 0.9 1"/>
      </body>
      <body name="wheel2" pos="0.0207901 0.211111 0.212131" quat="0.923879 -0.380842 0.0375052 0">
        <inertial pos="0 0 0" mass="1" diaginertia="0.0006 0.0006 0.001"/>
        <joint name="wheel2_hinge"/>
        <geom size="0.08 0.02" type="cylinder" contype="0" conaffinity="0" rgba="0.2 0.4 0.9 1"/>
      </body>
      <body name="wheel3" pos="0.298556 0.0293996 0" quat="0.707107 -0.0692955 0.703703 0">
        <inertial pos="0 0 0" mass="1" diaginertia="0.0006 0.0006 0.001"/>
        <joint name="wheel3_hinge"/>
        <geom size="0.08 0.02" type="cylinder" contype="0" conaffinity="0" rgba="0.2 0.4 0.9 1"/>
      </body>
      <body name="wheel4" pos="0 -0.212132 0.212132" quat="0.92388 0.382683 0 0">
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
