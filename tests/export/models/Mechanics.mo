within ;
package Mechanics "Translational mechanics written from components (no Modelica Standard Library here)"
  type Position = Real(unit = "m");
  type Velocity = Real(unit = "m/s");
  type Force = Real(unit = "N");
  type Mass = Real(unit = "kg", min = 0);
  type TranslationalSpringConstant = Real(unit = "N/m", min = 0);
  type TranslationalDampingConstant = Real(unit = "N.s/m", min = 0);

  connector Flange "1D translational flange"
    Position s "absolute position of the flange";
    flow Force f "cut force into the flange";
  end Flange;

  partial model Compliant "two flanges, equal and opposite forces"
    Flange flange_a;
    Flange flange_b;
    Position s_rel "relative displacement";
    Force f "force from flange_a to flange_b";
  equation
    s_rel = flange_b.s - flange_a.s;
    flange_b.f = f;
    flange_a.f = -f;
  end Compliant;

  model Body "sliding mass"
    parameter Mass m = 1 "mass";
    Flange flange;
    Position s(start = 0, fixed = true) "position";
    Velocity v(start = 0, fixed = true) "velocity";
  equation
    s = flange.s;
    v = der(s);
    m*der(v) = flange.f;
  end Body;

  model Spring "linear spring"
    extends Compliant;
    parameter TranslationalSpringConstant c = 1 "spring constant";
    parameter Position s_rel0 = 0 "unstretched length";
  equation
    f = c*(s_rel - s_rel0);
  end Spring;

  model Damper "linear damper"
    extends Compliant;
    parameter TranslationalDampingConstant d = 0 "damping constant";
  equation
    f = d*der(s_rel);
  end Damper;

  model Fixed "flange at a fixed position"
    parameter Position s0 = 0 "position";
    Flange flange;
  equation
    flange.s = s0;
  end Fixed;

  model Push "force source, pushing the flange along +s"
    Flange flange;
    input Force F "applied force";
  equation
    flange.f = -F;
  end Push;

  model Lever "ideal lever: flange_b moves ratio times as far as flange_a"
    parameter Real ratio(unit = "1") = 2 "transmission ratio";
    Flange flange_a;
    Flange flange_b;
  equation
    flange_b.s = ratio*flange_a.s;
    flange_a.f + ratio*flange_b.f = 0;
  end Lever;

  model LeverMass "a mass driving a second one through a lever: a linear loop in the accelerations"
    Fixed wall;
    Spring k(c = 40);
    Body b1(m = 1, s(start = 0.1));
    Lever lever(ratio = 2);
    Body b2(m = 0.5, s(fixed = false), v(fixed = false));
    Damper d(d = 0.4);
    output Position x1 = b1.s "position of the driving mass";
    output Position x2 = b2.s "position of the driven mass";
  equation
    connect(wall.flange, k.flange_a);
    connect(k.flange_b, b1.flange);
    connect(b1.flange, lever.flange_a);
    connect(lever.flange_b, b2.flange);
    connect(b2.flange, d.flange_b);
    connect(wall.flange, d.flange_a);
  end LeverMass;

  model TwoMass "wall - spring/damper - mass 1 - spring/damper - mass 2 <- force"
    parameter Mass m1 = 1 "first mass";
    parameter Mass m2 = 0.5 "second mass";
    Fixed wall;
    Spring k1(c = 40);
    Damper d1(d = 0.8);
    Body b1(m = m1, s(start = 0.1));
    Spring k2(c = 25, s_rel0 = 0.05);
    Damper d2(d = 0.3);
    Body b2(m = m2, s(start = 0.2), v(start = -0.1));
    Push push;
    input Force F(start = 0) "force on the second mass";
    output Position x1 = b1.s "position of the first mass";
    output Position x2 = b2.s "position of the second mass";
    output Force f_wall = -wall.flange.f "force on the wall";
  equation
    push.F = F;
    connect(wall.flange, k1.flange_a);
    connect(wall.flange, d1.flange_a);
    connect(k1.flange_b, b1.flange);
    connect(d1.flange_b, b1.flange);
    connect(b1.flange, k2.flange_a);
    connect(b1.flange, d2.flange_a);
    connect(k2.flange_b, b2.flange);
    connect(d2.flange_b, b2.flange);
    connect(push.flange, b2.flange);
    annotation(experiment(StopTime = 2, Tolerance = 1e-10, Interval = 0.01));
  end TwoMass;

  model TwoMassReference "TwoMass with its input bound, for simulators that take no inputs"
    TwoMass sys;
  equation
    sys.F = 1.5;
  end TwoMassReference;
end Mechanics;
