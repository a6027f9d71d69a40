/*
 * fmu.c (or fmu_hybrid.c) with fixed-step RK4 in fmi2DoStep instead of adaptive DOPRI5
 * (pyco.export --solver rk4:N).
 *
 * The wrapper is included as it is (one text of fmu.c for DOPRI5 and RK4 builds; the committed
 * DOPRI5 FMUs carry it in sources/): its own fmi2DoStep is renamed to an unused internal function
 * and the one below is exported.  Everything else (Model Exchange, variable access, FMU state) is the wrapper's.
 * model.h defines NC (the number of relations) only for models read by rumoca: those use
 * fmu_hybrid.c, and only without events (NC == 0), since fixed substeps do not locate events.
 *
 * Each communication step [t, t + h] is split into RK4_SUBSTEPS equal substeps of classic
 * fourth-order Runge-Kutta with the inputs held (zero-order hold), so a step costs exactly
 * 4 * RK4_SUBSTEPS evaluations of the right-hand side.  There is no error control: the
 * tolerance of fmi2SetupExperiment is accepted and ignored.  When that is accurate enough:
 * docs/solver.md in pyco.
 */
#include "fmi2Functions.h" /* declares the exported fmi2DoStep before it is renamed */
#include "model.h"

#ifndef RK4_SUBSTEPS
#error "model.h must define RK4_SUBSTEPS for fmu_rk4.c (pyco.export --solver rk4:N writes it)"
#endif

#undef fmi2DoStep
#define fmi2DoStep pyco_dopri5_do_step_unused
#ifdef NC
#if NC > 0
#error "fmu_rk4.c: a model with events needs DOPRI5 with event location (pyco.export --solver dopri5)"
#endif
#include "fmu_hybrid.c"
#else
#include "fmu.c"
#endif
#undef fmi2DoStep
#define fmi2DoStep fmi2FullName(fmi2DoStep)

/* one classic RK4 step of length h from (t, x) into xn; stages in c->k[0..3], c->xs */
static void rk4_step(Instance *c, double t, const double *x, double h, double *xn) {
    double *xs = c->xs;
    double(*k)[ALLOC(NX)] = c->k;
    int i;
    eval_ode(c, t, x, k[0]);
    for (i = 0; i < NX; i++) xs[i] = x[i] + 0.5 * h * k[0][i];
    eval_ode(c, t + 0.5 * h, xs, k[1]);
    for (i = 0; i < NX; i++) xs[i] = x[i] + 0.5 * h * k[1][i];
    eval_ode(c, t + 0.5 * h, xs, k[2]);
    for (i = 0; i < NX; i++) xs[i] = x[i] + h * k[2][i];
    eval_ode(c, t + h, xs, k[3]);
    for (i = 0; i < NX; i++) xn[i] = x[i] + h / 6.0 * (k[0][i] + 2.0 * k[1][i] + 2.0 * k[2][i] + k[3][i]);
}

static fmi2Status integrate_rk4(Instance *c, double t0, double t1) {
    double *x = c->s.x, *xn = c->xn;
    double H = (t1 - t0) / RK4_SUBSTEPS;
    int n;
    for (n = 0; n < RK4_SUBSTEPS && NX > 0; n++) {
        /* substep times from t0, not accumulated, so the last substep ends on t1 */
        double t = t0 + n * H, h = (n + 1 == RK4_SUBSTEPS) ? t1 - t : H;
        rk4_step(c, t, x, h, xn);
        if (!all_finite(xn, NX))
            return fail(c, "fmi2DoStep", "the state became non-finite at t = %.17g (RK4 substep %.3g)", t, h);
        memcpy(x, xn, sizeof(double) * NX);
    }
    c->s.time = t1;
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *c = (Instance *)comp;
    fmi2Status st;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!c) return fmi2Error;
    if (c->s.phase != PH_RUN) return fail(c, "fmi2DoStep", "the FMU is not initialized (or has failed)");
    if (!(h > 0)) return fail(c, "fmi2DoStep", "communication step size must be positive, got %g", h);
    if (fabs(t - c->s.time) > 1e-9 * fmax(1.0, fabs(t)))
        return fail(c, "fmi2DoStep", "communication point %.17g does not match the FMU's time %.17g", t, c->s.time);
    /* no refresh() before the step (fmu_hybrid.c's DoStep has one): the right-hand side reads only
       t, x, u and p, and q, xdot and y are recomputed on their next read since the step marks them
       stale; it would cost one more evaluation of the model per step, a fifth of RK4's work at one
       substep */
    st = integrate_rk4(c, c->s.time, t + h);
#ifdef NC
    c->dirty = 1; /* fmu_hybrid.c recomputes everything at once */
#else
    c->stale |= STALE_XDOT | STALE_Y; /* fmu.c recomputes each group on its first read */
#endif
    if (st != fmi2OK) c->s.phase = PH_ERROR;
    return st;
}
