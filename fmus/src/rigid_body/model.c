/*
 * rigid_body: angular-velocity dynamics of a rigid body (a small spacecraft,
 * or a drone's attitude rates) with three body-axis actuators, n = 3.
 *
 * Euler's equations in principal axes, J = diag(J1, J2, J3), with torque
 * tau = J u + J d(t) (u and d are angular accelerations) and quadratic
 * aerodynamic damping:
 *
 *     J wdot = -w x (J w) + J u + J d(t) - J c w|w|
 *     wdot   = f(w) + u + d(t)
 *     f(w)   = -J^{-1} (w x (J w)) - c w|w|        (componentwise w_i |w_i|)
 *
 * Componentwise, with h = J w:
 *     f1 = -(w2 h3 - w3 h2) / J1 - c w1 |w1|
 *     f2 = -(w3 h1 - w1 h3) / J2 - c w2 |w2|
 *     f3 = -(w1 h2 - w2 h1) / J3 - c w3 |w3|
 *
 * Units: w [rad/s], u, d, f [rad/s^2], J [kg m^2], c [1/rad].
 * Defaults J = (0.12, 0.09, 0.17) kg m^2: a uniform 10 kg box of about
 * 0.29 x 0.35 x 0.15 m (a microsatellite). All three differ, so the
 * gyroscopic coupling is fully three-dimensional, and J1 is the intermediate
 * axis (spin about it is unstable: a good stress test for a controller).
 * c = 0.05 1/rad. For c = 0, u = 0, d = 0 the kinetic energy
 * 1/2 sum J_i w_i^2 and |J w| are conserved.
 */
#include <math.h>

#include "../common/model.h"

void model_drift(const ModelState *s, const double *w, double *f)
{
    const double J1 = s->rp[RP_J1], J2 = s->rp[RP_J2], J3 = s->rp[RP_J3], c = s->rp[RP_c];
    const double h1 = J1 * w[0], h2 = J2 * w[1], h3 = J3 * w[2];
    f[0] = -(w[1] * h3 - w[2] * h2) / J1 - c * w[0] * fabs(w[0]);
    f[1] = -(w[2] * h1 - w[0] * h3) / J2 - c * w[1] * fabs(w[1]);
    f[2] = -(w[0] * h2 - w[1] * h1) / J3 - c * w[2] * fabs(w[2]);
}

/* Refuse inertias no rigid body can have: positive, and each principal
 * moment at most the sum of the other two (equality: a flat plate). */
Status model_validate(ModelInstance *m)
{
    const double J1 = m->s.rp[RP_J1], J2 = m->s.rp[RP_J2], J3 = m->s.rp[RP_J3], c = m->s.rp[RP_c];
    if (!(J1 > 0 && J2 > 0 && J3 > 0) || J1 > J2 + J3 || J2 > J1 + J3 || J3 > J1 + J2) {
        core_log(m, STATUS_ERROR, "logStatusError",
                 "Inertias J = (%g, %g, %g) are not those of a rigid body (need J_i > 0 and the triangle "
                 "inequality).", J1, J2, J3);
        return STATUS_ERROR;
    }
    if (!(c >= 0)) {
        core_log(m, STATUS_ERROR, "logStatusError", "Damping c = %g must be >= 0.", c);
        return STATUS_ERROR;
    }
    return STATUS_OK;
}

Status model_before_step(ModelInstance *m, double t, double h)
{
    (void)m; (void)t; (void)h;
    return STATUS_OK;
}
