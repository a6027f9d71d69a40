within ;
package Constructs "One small model per construct the exporter translates"
  type Current = Real(unit = "A");
  type Voltage = Real(unit = "V");
  type Resistance = Real(unit = "Ohm", min = 0);
  type Inductance = Real(unit = "H", min = 0);

  model RL "locally declared types on the input and the output (pymoca dropped both prefixes)"
    parameter Resistance R = 2 "resistance";
    parameter Inductance L = 0.5 "inductance";
    final parameter Real tau(unit = "s") = L/R "time constant";
    final parameter Real turns(unit = "1") = 100 "number of turns (final, a literal)";
    input Voltage v(start = 3) "supply voltage";
    output Current i(start = 0, fixed = true) "current";
    output Real p(unit = "W") = v*i "power drawn";
  equation
    L*der(i) = v - R*i;
  end RL;

  function saturate "limit with an algorithm section"
    input Real u;
    input Real limit = 1;
    output Real y;
  protected
    Real a;
  algorithm
    a := abs(limit);
    y := u;
    if y > a then
      y := a;
    elseif y < -a then
      y := -a;
    end if;
  end saturate;

  function horner "a polynomial with coefficients c[1] (highest power) .. c[n], by a for-loop"
    input Real x;
    input Real c[:];
    output Real y;
  algorithm
    y := 0;
    for i in 1:size(c, 1) loop
      y := y*x + c[i];
    end for;
  end horner;

  model Functions "functions with algorithm sections (if, for, array input), inlined"
    parameter Real k = 3;
    parameter Real c[3] = {0.5, -1, 2} "coefficients of p(x) = 0.5 x^2 - x + 2";
    Real x(start = 2, fixed = true);
    Real p "p(x)";
  equation
    der(x) = -k*saturate(x, 0.5)*noEvent(if x > 0 then 1 else 0.5);
    p = horner(x, c);
  end Functions;

  model SmoothIf "smooth() and a parameter-dependent if-expression"
    parameter Real a = 1.5;
    parameter Real sw = 1;
    Real x(start = 1, fixed = true);
    Real y;
  equation
    der(x) = -(if sw > 0 then a else 2*a)*x + smooth(1, if x > 0.5 then (x - 0.5)^2 else 0);
    y = 2*x;
  end SmoothIf;

  model ArrayParams "array variables, an array parameter, a matrix product, for-equations"
    parameter Integer n = 3;
    parameter Real A[n, n] = [-1, 0.5, 0; 0, -2, 1; 0.2, 0, -0.5] "system matrix";
    parameter Real x0[n] = {1, 2, 3} "initial state";
    Real x[n](start = x0, each fixed = true) "state";
    Real e "energy";
    output Real xs[n] "scaled state";
  equation
    der(x) = A*x;
    e = sum(x[i]^2 for i in 1:n);
    for i in 1:n loop
      xs[i] = i*x[i];
    end for;
  end ArrayParams;

  model LinearLoop "a linear algebraic loop: z and w must be solved together"
    parameter Real k = 2;
    Real x(start = 1, fixed = true);
    Real z;
    Real w;
  equation
    z + w = 1;
    z - 3*w = x;
    der(x) = -k*z;
  end LinearLoop;

  partial model Decay "a base with a parameter, a state and its equation"
    parameter Real k = 1 "rate";
    Real x(start = 1, fixed = true);
    Real u "forcing, defined by the extending model";
  equation
    der(x) = -k*x + u;
  end Decay;

  model Extended "extends with modifiers and an added equation"
    extends Decay(k = 4, x(start = 3));
  equation
    u = 0.5*sin(time);
  end Extended;
end Constructs;
