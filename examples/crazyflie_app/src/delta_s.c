/* Delta s by finite differences at the policy rate: see delta_s.h. */
#include "delta_s.h"

void delta_s_init(delta_s_t *d, float policy_hz)
{
    d->dt = 1.0f / policy_hz;
    d->primed = 0;
    for (int k = 0; k < 3; k++) {
        d->prev_target[k] = 0.0f;
        d->prev_target_vel[k] = 0.0f;
        d->prev_vel[k] = 0.0f;
    }
}

void delta_s_update(delta_s_t *d, const float target[3], const float pos[3], const float vel[3], float out[9])
{
    if (!d->primed) {  /* the env's reset: no motion history yet */
        for (int k = 0; k < 3; k++) {
            d->prev_target[k] = target[k];
            d->prev_target_vel[k] = 0.0f;
            d->prev_vel[k] = vel[k];
        }
        d->primed = 1;
    }
    for (int k = 0; k < 3; k++) {
        /* the same float operations in the same order as the env, so that the values match */
        const float target_vel = (target[k] - d->prev_target[k]) / d->dt;
        const float target_acc = (target_vel - d->prev_target_vel[k]) / d->dt;
        const float acc = (vel[k] - d->prev_vel[k]) / d->dt;
        out[k] = target[k] - pos[k];
        out[3 + k] = target_vel - vel[k];
        out[6 + k] = target_acc - acc;
        d->prev_target[k] = target[k];
        d->prev_target_vel[k] = target_vel;
        d->prev_vel[k] = vel[k];
    }
}
