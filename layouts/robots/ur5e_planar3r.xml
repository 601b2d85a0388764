<!-- A planar three-joint arm (task x y rz): the UR5e's three parallel-axis joints (shoulder lift,
     elbow, wrist 1) laid flat, with the shoulder pan locked and wrists 2 and 3 locked at 0.
     The world frame is the UR5e's DH frame 1, so the three joint axes are vertical (world z) and
     gravity does no work on them (g(q) = 0, as in the paper's example). The bodies, inertias and
     joint ranges are those of robots/ur5e.xml unchanged (sources: Universal Robots' DH parameter
     table and Universal_Robots_ROS2_Description; see that file): link lengths |a2| = 0.425 m,
     |a3| = 0.3922 m, and d5 = 0.0997 m from the wrist-1 axis to the flange in the plane; the
     flange sits d4 + d6 = 0.2329 m above the plane of the shoulder. The locked wrist 2 and 3 bodies
     are rigid parts of the third link. -->
<mujoco model="ur5e_planar3r">
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <body name="upper_arm" pos="-0.425 0 0">
      <joint name="shoulder_lift" axis="0 0 1" pos="0.425 0 0" range="-6.283185307179586 6.283185307179586"/>
      <inertial pos="0.2125 0 0.11336" mass="8.058"
                fullinertia="0.01505885 0.33388086 0.33247207 -0.00005400 0.00000563 -0.00000181"/>
      <body name="forearm" pos="-0.3922 0 0">
        <joint name="elbow" axis="0 0 1" pos="0.3922 0 0" range="-3.141592653589793 3.141592653589793"/>
        <inertial pos="0.15 0 0.0265" mass="2.846"
                  fullinertia="0.00399632 0.07879254 0.07848510 -0.00001365 0.00137272 -0.00000660"/>
        <body name="wrist_1" pos="0 0 0.1333" quat="1 1 0 0">
          <joint name="wrist_1" axis="0 1 0" pos="0 -0.1333 0" range="-6.283185307179586 6.283185307179586"/>
          <inertial pos="0 -0.0018 0.01634" mass="1.37"
                    fullinertia="0.00165491 0.00135962 0.00126279 -0.00000282 -0.00000438 0.00010157"/>
          <body name="wrist_2" pos="0 0 0.0997" quat="1 -1 0 0">
            <inertial pos="0 0.0018 0.01634" mass="1.3"
                      fullinertia="0.00135617 0.00127827 0.00096614 -0.00000274 0.00000444 -0.00005048"/>
            <body name="wrist_3" pos="0 0 0.0996">
              <inertial pos="0 0 -0.001159" mass="0.365"
                        fullinertia="0.00018694 0.00018908 0.00025756 0.00000006 -0.00000017 -0.00000092"/>
              <site name="flange"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
