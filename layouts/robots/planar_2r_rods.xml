<!-- The paper's example arm (Park et al., Table I) with uniform rods for links: two revolute
     joints about z, l1 = l2 = 1 m, 1 kg links, each with I = m l^2 / 12 = 1/12 kg m^2 about its
     midpoint across the link (along it 1e-10: MuJoCo rejects zero inertia on a moving body).
     Horizontal: gravity along -z, so g(q) = 0. -->
<mujoco model="planar_2r_rods">
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <body name="link1">
      <joint name="q1" type="hinge" axis="0 0 1" range="-0.5235987755982988 3.665191429188092"/>
      <inertial pos="0.5 0 0" mass="1" diaginertia="1e-10 0.0833333333333333 0.0833333333333333"/>
      <body name="link2" pos="1 0 0">
        <joint name="q2" type="hinge" axis="0 0 1" range="0 2.5132741228718345"/>
        <inertial pos="0.5 0 0" mass="1" diaginertia="1e-10 0.0833333333333333 0.0833333333333333"/>
        <site name="tool" pos="1 0 0"/>
      </body>
    </body>
  </worldbody>
</mujoco>
