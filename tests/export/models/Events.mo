within ;
package Events "Events: when/reinit/pre, if-expressions with state events, time events"
  type Height = Real(unit = "m", min = -1e-6);
  type Velocity = Real(unit = "m/s");

  model BouncingBall "a ball dropped from h0, losing a share of its speed at each bounce"
    parameter Height h0 = 1 "initial height";
    parameter Real e(min = 0, max = 1) = 0.8 "coefficient of restitution";
    parameter Real g(unit = "m/s2") = 9.81 "gravity";
    output Height h(start = h0, fixed = true) "height";
    output Velocity v(start = 0, fixed = true) "velocity";
  equation
    der(h) = v;
    der(v) = -g;
    when h < 0 then
      reinit(v, -e*pre(v));
    end when;
    annotation(experiment(StopTime = 3, Tolerance = 1e-10));
  end BouncingBall;

  model Switched "a state event in an if-expression and a time event"
    parameter Real a = 1;
    output Real x(start = 1, fixed = true);
    output Real y;
  equation
    der(x) = if x > 0.5 then -a*x else -2*a*x + (if time > 1.2 then 1 else 0);
    y = if x > 0.5 then 1 else 0;
  end Switched;
  model Chattering "the sign of x pushes x back across zero: events accumulate at t = 1"
    Real x(start = 1, fixed = true);
  equation
    der(x) = if x > 0 then -1 else 1;
  end Chattering;
  model TimeSwitch "a forcing term switched on by a relation on time (its root lands exactly on 0)"
    parameter Real T = 1.2 "switch time";
    output Real x(start = 1, fixed = true);
  equation
    der(x) = -x + (if time > T then 1 else 0);
  end TimeSwitch;
  model TimeSwitchEquation "the same with >= and an if-equation"
    parameter Real T = 0.3 "switch time";
    output Real x(start = 1, fixed = true);
    Real f;
  equation
    if time >= T then
      f = 1;
    else
      f = 0;
    end if;
    der(x) = -x + f;
  end TimeSwitchEquation;
  model Tank "fills at rate 1 until full, then holds: the indicator stays 0 past the event"
    output Real level(start = 0, fixed = true);
  equation
    der(level) = if level > 1 then 0 else 1;
  end Tank;
  model Ramp "a relation on an indicator that sits at 0 until t = 1 and then rises"
    output Real x(start = 0, fixed = true);
    Real w;
  equation
    w = max(time - 1, 0);
    der(x) = if w > 0 then 1 else 0;
  end Ramp;
end Events;
