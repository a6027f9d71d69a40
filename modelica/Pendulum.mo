within ;
model Pendulum "Damped rigid pendulum driven by a joint torque: the second plant that proves the build generic"
  parameter Real m(unit = "kg") = 0.5 "Point mass at the end of the rod";
  parameter Real l(unit = "m") = 0.3 "Rod length";
  parameter Real b(unit = "N.m.s/rad") = 0.02 "Viscous friction in the joint";
  parameter Real g(unit = "m/s2") = 9.81 "Gravitational acceleration (positive: phi = 0 hangs down)";
  parameter Real J(unit = "kg.m2") = m*l^2 "Moment of inertia about the joint";
  parameter Real phi0(unit = "rad") = 0.5 "Initial angle from the downward vertical";
  parameter Real omega0(unit = "rad/s") = 0 "Initial angular velocity";
  input Real tau(start = 0, unit = "N.m") "Torque applied at the joint";
  output Real phi(start = phi0, fixed = true, unit = "rad") "Angle from the downward vertical";
  output Real omega(start = omega0, fixed = true, unit = "rad/s") "Angular velocity";
  output Real x_tip(unit = "m") "Horizontal position of the mass";
equation
  der(phi) = omega;
  J*der(omega) = tau - b*omega - m*g*l*sin(phi);
  x_tip = l*sin(phi);
  annotation(experiment(StartTime = 0, StopTime = 10, Tolerance = 1e-10, Interval = 0.001));
end Pendulum;
