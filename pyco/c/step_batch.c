/*
 * One call from Python steps a whole batch of FMU instances: for each active instance, set its
 * inputs, fmi2DoStep, get its outputs.  The FMI functions are passed as pointers taken from the
 * FMU's own shared library, so this helper knows nothing of any particular FMU.
 *
 * Built on first use by pyco.fmi (gcc -O2 -shared) and cached; see ../fmi.py.
 */
#include <stddef.h>

typedef int (*SetReal)(void *, const unsigned int *, size_t, const double *);
typedef int (*DoStep)(void *, double, double, int);
typedef int (*GetReal)(void *, const unsigned int *, size_t, double *);

int pyco_step_batch(void *set_fn, void *step_fn, void *get_fn, void *const *components, const int *active, int n,
                    const unsigned int *in_vr, size_t n_in, const double *u, double t, double h,
                    const unsigned int *out_vr, size_t n_out, double *y, int *status) {
    SetReal set = (SetReal)set_fn;
    DoStep step = (DoStep)step_fn;
    GetReal get = (GetReal)get_fn;
    int i, failures = 0;
    for (i = 0; i < n; i++) {
        int s = 0;
        if (!active[i]) continue;
        if (n_in) s = set(components[i], in_vr, n_in, u + (size_t)i * n_in);
        if (s <= 1) s = step(components[i], t, h, 1);
        if (s <= 1) s = get(components[i], out_vr, n_out, y + (size_t)i * n_out);
        status[i] = s;
        if (s > 1) failures++;
    }
    return failures;
}

int pyco_get_batch(void *get_fn, void *const *components, int n, const unsigned int *out_vr, size_t n_out,
                   double *y, int *status) {
    GetReal get = (GetReal)get_fn;
    int i, failures = 0;
    for (i = 0; i < n; i++) {
        status[i] = get(components[i], out_vr, n_out, y + (size_t)i * n_out);
        if (status[i] > 1) failures++;
    }
    return failures;
}
