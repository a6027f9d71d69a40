within ;
model Heat "1D heat conduction in a rod of n lumped segments, heated at the left end"
  type Temperature = Real(unit = "K", min = 0, nominal = 300);
  type HeatFlowRate = Real(unit = "W");
  parameter Integer n = 5 "number of segments";
  parameter Real C(unit = "J/K", min = 0) = 10 "heat capacity of one segment";
  parameter Real G(unit = "W/K", min = 0) = 2 "conductance between neighbouring segments";
  parameter Real Ga(unit = "W/K", min = 0) = 0.5 "conductance from the last segment to ambient";
  parameter Temperature Ta = 293.15 "ambient temperature";
  parameter Temperature T0[n] = {300, 305, 310, 315, 320} "initial temperatures";
  Temperature T[n](start = T0, each fixed = true) "segment temperatures";
  HeatFlowRate Q[n + 1] "heat flow into segment i from the left";
  input HeatFlowRate P(start = 0) "heater power at the left end";
  output Temperature T_end = T[n] "temperature of the last segment";
equation
  Q[1] = P;
  for i in 2:n loop
    Q[i] = G*(T[i - 1] - T[i]);
  end for;
  Q[n + 1] = Ga*(T[n] - Ta);
  for i in 1:n loop
    C*der(T[i]) = Q[i] - Q[i + 1];
  end for;
  annotation(experiment(StopTime = 20, Tolerance = 1e-10, Interval = 0.1));
end Heat;

model HeatReference "Heat with its input bound, for simulators that take no inputs"
  Heat sys;
equation
  sys.P = 4;
end HeatReference;
