<!--
  Modified SLIP biped of Celik's dissertation, Chapter 3 and Appendix A.

  Planar in MuJoCo's x-z plane (the thesis' y is MuJoCo's z).  The joint values
  are the thesis' generalised coordinates p (eq. 3.2): hip position x, y [m],
  hip-to-foot leg lengths l_R, l_L [m], trunk angle theta_t and hip (leg) angles
  theta_R, theta_L [rad], all from the vertical.  theta_t < 0 leans the trunk
  forward; theta_R, theta_L > 0 flex the hip (foot ahead of the hip).
  The legs hang from a non-rotating hip body, so their hinge angles are absolute.

  Masses, inertias and lengths (Appendix A): m_body = 11.98 kg,
  m_t = 0.6594 m_body, m_leg = 0.1569 m_body, m_f = 0.0134 m_body,
  I_t = 0.1110 m_body l0^2, I_leg = 0.0326 m_body l0^2, l0 = 1 m,
  z_t = 0.34 m (trunk COM above the hip), z_leg = 0.38 m (upper-leg COM below it).
  Leg spring and damper k_leg = 1000 N/m about l0, b_leg = 100 N s/m.

  Integrator: RK4 at 0.25 ms (100 steps per 25 ms control period): 0.5 ms is beyond RK4's
  stability for the stance friction tanh(c xdot_f) at 1 BW; see docs/model-notes.md.

  Foot-floor contact is the thesis' Marhefka-Orin law (eqs. 3.9-3.13), computed by
  gait_envs' native passive-force callback at the sites with site_user[0] = 1:
    user = "law a[N/m^3] b[s/m] c[s/m] mu s_height[m] s_tension[-]"
  Friction is cone-bounded: GRF_x = mu GRF_y tanh(c xdot_f) (eq. 3.13, c = 50 s/m).
  s_tension > 0 keeps the floor from pulling (no sticky tensile force, thesis Ch. 3).
  MuJoCo's own collision is disabled.  See docs/model-notes.md for s_height.

  jnt_range and ctrlrange hold Appendix A's bounds; the joint ranges are not
  enforced by MuJoCo (limited="false"): tasks and the optimiser read them.
-->
<mujoco model="slip_biped">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.00025" integrator="RK4" gravity="0 0 -9.81">
    <!-- autoreset off: a diverging state shows as NaN (a fall for the env, a rejected step
         for the optimiser) instead of silently jumping back to qpos0. -->
    <flag contact="disable" autoreset="disable"/>
  </option>
  <size nuser_site="7" nuserdata="6"/>

  <visual>
    <global offwidth="960" offheight="540"/>
    <headlight ambient="0.5 0.5 0.5" diffuse="0.4 0.4 0.4"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.92 0.92 0.92" rgb2="0.8 0.8 0.8" width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true"/>
  </asset>

  <default>
    <geom contype="0" conaffinity="0" group="1"/>
    <site group="3" size="0.02"/>
    <default class="leg_geom">
      <geom type="capsule" size="0.025" rgba="0.35 0.45 0.7 1"/>
    </default>
  </default>

  <worldbody>
    <light pos="0 -3 4" dir="0 1 -1"/>
    <geom name="floor" type="plane" size="0 0 0.05" pos="10 0 0" material="grid"/>
    <site name="finish_line" type="box" size="0.01 1 0.002" pos="20 0 0.002" rgba="0.8 0.1 0.1 1" group="1"/>
    <body name="hip" pos="0 0 1">
      <camera name="track" mode="trackcom" pos="0 -4 0" xyaxes="1 0 0 0 0 1"/>
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 0 1" ref="1"/>
      <!-- MuJoCo refuses massless moving bodies: 1e-9 kg / kg m^2 here and for the point
           feet is below any measurable effect (relative 1e-10 on M). -->
      <inertial pos="0 0 0" mass="1e-9" diaginertia="1e-9 1e-9 1e-9"/>
      <body name="trunk">
        <joint name="theta_t" type="hinge" axis="0 -1 0" range="-1.5707963267948966 1.5707963267948966" limited="false"/>
        <inertial pos="0 0 0.34" mass="7.899612" diaginertia="1.32978 1.32978 1.32978"/>
        <geom name="trunk" type="capsule" fromto="0 0 0 0 0 0.68" size="0.07" rgba="0.8 0.6 0.4 1"/>
      </body>
      <body name="leg_R">
        <joint name="theta_R" type="hinge" axis="0 -1 0" range="-1.5707963267948966 1.5707963267948966" limited="false"/>
        <inertial pos="0 0 -0.38" mass="1.879662" diaginertia="0.390548 0.390548 0.390548"/>
        <geom name="thigh_R" class="leg_geom" fromto="0 0 0 0 0 -0.55"/>
        <body name="foot_R" pos="0 0 -1">
          <joint name="l_R" type="slide" axis="0 0 -1" ref="1" range="0.7 1.3" limited="false"
                 stiffness="1000" springref="1" damping="100"/>
          <inertial pos="0 0 0" mass="0.160532" diaginertia="1e-9 1e-9 1e-9"/>
          <geom name="shank_R" type="capsule" fromto="0 0 0 0 0 0.6" size="0.015" rgba="0.2 0.25 0.45 1"/>
          <geom name="foot_R" type="sphere" size="0.03" rgba="0.2 0.25 0.45 1"/>
          <site name="foot_R" user="1 5e7 0.75 50 0.6 0.001 0.01"/>
        </body>
      </body>
      <body name="leg_L">
        <joint name="theta_L" type="hinge" axis="0 -1 0" range="-1.5707963267948966 1.5707963267948966" limited="false"/>
        <inertial pos="0 0 -0.38" mass="1.879662" diaginertia="0.390548 0.390548 0.390548"/>
        <geom name="thigh_L" class="leg_geom" fromto="0 0 0 0 0 -0.55" rgba="0.55 0.6 0.8 1"/>
        <body name="foot_L" pos="0 0 -1">
          <joint name="l_L" type="slide" axis="0 0 -1" ref="1" range="0.7 1.3" limited="false"
                 stiffness="1000" springref="1" damping="100"/>
          <inertial pos="0 0 0" mass="0.160532" diaginertia="1e-9 1e-9 1e-9"/>
          <geom name="shank_L" type="capsule" fromto="0 0 0 0 0 0.6" size="0.015" rgba="0.4 0.45 0.6 1"/>
          <geom name="foot_L" type="sphere" size="0.03" rgba="0.4 0.45 0.6 1"/>
          <site name="foot_L" user="1 5e7 0.75 50 0.6 0.001 0.01"/>
        </body>
      </body>
    </body>
  </worldbody>

  <tendon>
    <!-- Hip torque acts between trunk and leg: +T on the leg, -T on the trunk (eqs. f5-f7). -->
    <fixed name="hip_R"><joint joint="theta_R" coef="1"/><joint joint="theta_t" coef="-1"/></fixed>
    <fixed name="hip_L"><joint joint="theta_L" coef="1"/><joint joint="theta_t" coef="-1"/></fixed>
  </tendon>

  <actuator>
    <motor name="T_R" tendon="hip_R" ctrlrange="-140 140"/>
    <motor name="T_L" tendon="hip_L" ctrlrange="-140 140"/>
    <motor name="F_R" joint="l_R" ctrlrange="-400 400"/>
    <motor name="F_L" joint="l_L" ctrlrange="-400 400"/>
  </actuator>
</mujoco>
