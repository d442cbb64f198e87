/*
 * arm: a two-link planar arm in a vertical plane, x = [q1, q2, dq1, dq2],
 * inputs the joint torques tau1, tau2 (second order: MODEL_SECOND_ORDER),
 *
 *     M(q) qddot + C(q, qdot) qdot + G(q) + F qdot = tau,
 *     qddot = M(q)^-1 (tau - C qdot - G - F qdot) + d(t),   d(t) = d_amp cos(d_freq t).
 *
 * q1 is link 1's angle from the horizontal, q2 link 2's relative to link 1;
 * link i has mass m_i, inertia I_i about its centre of mass at lc_i from its
 * joint, l1 the length of link 1; payload scales link 2's mass (m2b below).
 * With c2 = cos q2, s2 = sin q2, h = m2b l1 lc2 s2:
 *
 *     M11 = I1 + m1 lc1^2 + I2 + m2b (l1^2 + lc2^2 + 2 l1 lc2 c2)
 *     M12 = I2 + m2b (lc2^2 + l1 lc2 c2),   M22 = I2 + m2b lc2^2
 *     C qdot = [-h dq2 (2 dq1 + dq2), h dq1^2]
 *     G1 = (m1 lc1 + m2b l1) g cos q1 + m2b lc2 g cos(q1 + q2),  G2 = m2b lc2 g cos(q1 + q2)
 *     F = diag(fv1, fv2)
 *
 * The expressions are spelled exactly as plants/arm_model.py `acceleration`
 * spells them (same operations, same order), so the FMU and the built-in arm
 * agree to rounding. Units: q [rad], dq [rad/s], tau [N.m], m [kg], l [m],
 * I [kg.m2], g [m/s2], fv [N.m.s/rad].
 */
#include <math.h>

#include "../common/model.h"

/* k = [dq; qddot(tau) + d]; k may not be x. */
static void accel(const ModelState *s, const double *x, double tau1, double tau2, double d, double *k)
{
    const double *p = s->rp;
    const double m2 = p[RP_m2] * p[RP_payload];
    const double l1 = p[RP_l1], lc2 = p[RP_lc2], w1 = x[2], w2 = x[3];
    const double c2 = cos(x[1]);
    const double s2 = sin(x[1]);
    const double a11 = p[RP_i1] + p[RP_m1] * p[RP_lc1] * p[RP_lc1] + p[RP_i2]
                       + m2 * (l1 * l1 + lc2 * lc2 + 2.0 * l1 * lc2 * c2);
    const double a12 = p[RP_i2] + m2 * (lc2 * lc2 + l1 * lc2 * c2);
    const double a22 = p[RP_i2] + m2 * lc2 * lc2;
    const double h = m2 * l1 * lc2 * s2;
    const double g12 = m2 * lc2 * p[RP_g] * cos(x[0] + x[1]);
    const double g1 = (p[RP_m1] * p[RP_lc1] + m2 * l1) * p[RP_g] * cos(x[0]) + g12;
    const double b1 = tau1 + h * w2 * (2.0 * w1 + w2) - g1 - p[RP_fv1] * w1;
    const double b2 = tau2 - h * w1 * w1 - g12 - p[RP_fv2] * w2;
    const double det = a11 * a22 - a12 * a12;
    k[0] = w1;
    k[1] = w2;
    k[2] = (a22 * b1 - a12 * b2) / det + d;
    k[3] = (a11 * b2 - a12 * b1) / det + d;
}

void model_rhs(const ModelState *s, const double *x, double d, double *dx)
{
    accel(s, x, s->u[0], s->u[1], d, dx);
}

/* The true drift: the state derivative with zero torque and no disturbance. */
void model_drift(const ModelState *s, const double *x, double *f)
{
    accel(s, x, 0.0, 0.0, 0.0, f);
}

/* Refuse parameters no arm has: masses, lengths, inertias and the payload factor > 0,
 * gravity and friction >= 0. */
Status model_validate(ModelInstance *m)
{
    static const struct { int index; const char *name; int strict; } CHECKS[] = {
        { RP_m1, "m1", 1 }, { RP_m2, "m2", 1 }, { RP_l1, "l1", 1 }, { RP_lc1, "lc1", 1 },
        { RP_lc2, "lc2", 1 }, { RP_i1, "i1", 1 }, { RP_i2, "i2", 1 }, { RP_payload, "payload", 1 },
        { RP_g, "g", 0 }, { RP_fv1, "fv1", 0 }, { RP_fv2, "fv2", 0 },
    };
    size_t k;
    for (k = 0; k < sizeof(CHECKS) / sizeof(CHECKS[0]); k++) {
        const double v = m->s.rp[CHECKS[k].index];
        if (CHECKS[k].strict ? !(v > 0) : !(v >= 0)) {
            core_log(m, STATUS_ERROR, "logStatusError", "Arm parameter %s = %g must be %s 0.", CHECKS[k].name, v,
                     CHECKS[k].strict ? ">" : ">=");
            return STATUS_ERROR;
        }
    }
    return STATUS_OK;
}

Status model_before_step(ModelInstance *m, double t, double h)
{
    (void)m; (void)t; (void)h;
    return STATUS_OK;
}
