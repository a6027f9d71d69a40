within ;
model DFJM "Double flexible joint manipulator: rotary servo with a link on two springs (Eqs. 8-12, Table 1)"
  // The Modelica Standard Library is not available to the exporter, so pi is spelled out.
  constant Real pi = 3.14159265358979323846;

  // Table 1: primary physical parameters. m and h drift in the uncertainty study, so they
  // (like every primary parameter) are tunable during a run.
  parameter Real m(unit = "kg") = 0.403 "Mass of the link";
  parameter Real h(unit = "m") = 0.06 "Height of the link's centre of mass above the joint";
  parameter Real g(unit = "m/s2") = -9.81 "Gravitational acceleration (Table 1 sign: a hanging link)";
  parameter Real eta_g(unit = "1") = 0.9 "Gearbox efficiency";
  parameter Real eta_m(unit = "1") = 0.69 "Motor efficiency";
  parameter Real R_m(unit = "Ohm") = 2.6 "Armature resistance";
  parameter Real K_g(unit = "1") = 70 "Total high-gear ratio";
  parameter Real K_t(unit = "N.m/A") = 7.67e-3 "Motor torque constant";
  parameter Real K_m(unit = "V.s/rad") = 7.67e-3 "Motor back-EMF constant";
  parameter Real J_l(unit = "kg.m2") = 0.0035 "Moment of inertia of the link";
  parameter Real K_s(unit = "N.m/rad") = 1.2485 "Joint stiffness";
  parameter Real B_eq(unit = "N.m.s/rad") = 0.004 "Equivalent viscous damping coefficient";
  parameter Real J_eq(unit = "kg.m2") = 0.0026 "Equivalent moment of inertia of the motor side";

  // Eqs. 10-12: derived from the primary parameters, so a change of any of them keeps them consistent.
  parameter Real N1(unit = "1/s2") = -K_s*(J_eq + J_l)/(J_eq*J_l) "Coefficient of alpha in the deflection acceleration (Eq. 10)";
  parameter Real N2(unit = "1/s") = (eta_m*eta_g*K_t*K_m*K_g^2 + B_eq*R_m)/(R_m*J_eq) "Coefficient of theta_dot (Eq. 11)";
  parameter Real N3(unit = "rad/(V.s2)") = eta_m*eta_g*K_g*K_t/(R_m*J_eq) "Input gain of the armature voltage (Eq. 12)";

  // Initial state (Section 7: [-pi/180, 0, 0, 0]).
  parameter Real theta0(unit = "rad") = -pi/180 "Initial servo angle";
  parameter Real alpha0(unit = "rad") = 0 "Initial link deflection";
  parameter Real theta_dot0(unit = "rad/s") = 0 "Initial servo angular velocity";
  parameter Real alpha_dot0(unit = "rad/s") = 0 "Initial link deflection rate";

  input Real u(start = 0, unit = "V") "Armature voltage";
  input Real d(start = 0, unit = "rad/s2") "Disturbance added to the link's angular acceleration (Eq. 75 enters here)";

  output Real theta(start = theta0, fixed = true, unit = "rad") "Servo (link base) angle, x1";
  output Real alpha(start = alpha0, fixed = true, unit = "rad") "Link deflection angle, x2";
  output Real theta_dot(start = theta_dot0, fixed = true, unit = "rad/s") "Servo angular velocity, x3";
  output Real alpha_dot(start = alpha_dot0, fixed = true, unit = "rad/s") "Link deflection rate, x4";
  output Real tip(unit = "rad") "Link tip angle theta + alpha";
equation
  der(theta) = theta_dot;
  der(alpha) = alpha_dot;
  der(theta_dot) = K_s/J_eq*alpha - N2*theta_dot + N3*u;
  der(alpha_dot) = N1*alpha + N2*theta_dot + m*g*h/J_l*sin(theta + alpha) - N3*u + d;
  tip = theta + alpha;
  annotation(experiment(StartTime = 0, StopTime = 15, Tolerance = 1e-10, Interval = 0.001));
end DFJM;
