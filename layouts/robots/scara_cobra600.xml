<!-- A four-joint SCARA (task x y z rz) with the kinematics of the Adept Cobra 600 as modelled in
     P. Corke's Robotics Toolbox (roboticstoolbox/models/DH/Cobra600.py, standard DH: d1 = 0.387 m,
     a1 = 0.325 m, a2 = 0.275 m, alpha2 = pi, a prismatic quill of 0.210 m stroke, then a roll
     joint) and that model's joint ranges (J1 +-50 deg, J2 +-88 deg, J3 0 to 0.210 m).

     Masses and inertias are NOT manufacturer data: Adept publishes none for this arm. They are
     dtl_jax estimates for an arm of this size, stated here so that they can be replaced:
       link 1: 7 kg, centre of mass at mid-link, a uniform 0.325 m bar (I = m l^2 / 12 about y, z);
       link 2: 5 kg including the J3/J4 drives, centre of mass 0.2 m out;
       quill:  1 kg, a 0.3 m rod along z; tool flange 0.2 kg.
     The speed, acceleration and torque ratings in layouts/scara_conveyor.toml are estimates too.

     The site "tool" is the bottom of the quill: z = 0.387 m - q3 above the base. -->
<mujoco model="scara_cobra600">
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <body name="link1" pos="0 0 0.387">
      <joint name="j1" type="hinge" axis="0 0 1" range="-0.8726646259971648 0.8726646259971648"/>
      <inertial pos="0.1625 0 0" mass="7.0" diaginertia="0.0035 0.0616 0.0616"/>
      <body name="link2" pos="0.325 0 0">
        <joint name="j2" type="hinge" axis="0 0 1" range="-1.5358897417550099 1.5358897417550099"/>
        <inertial pos="0.2 0 0" mass="5.0" diaginertia="0.0025 0.0315 0.0315"/>
        <body name="quill" pos="0.275 0 0">
          <joint name="j3" type="slide" axis="0 0 -1" range="0 0.21"/>
          <inertial pos="0 0 0" mass="1.0" diaginertia="0.0075 0.0075 0.0001"/>
          <body name="flange">
            <joint name="j4" type="hinge" axis="0 0 1" range="-6.283185307179586 6.283185307179586"/>
            <inertial pos="0 0 0" mass="0.2" diaginertia="0.0002 0.0002 0.0002"/>
            <site name="tool"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
