/* Delta s, the follower policy's observation, from the pad's landing point and the follower's own
 * state estimate, exactly as the training env forms it (morpholander_jax/envs/landing.py,
 * LandingEnv._kinematics and _observe):
 *
 *   Delta s = (p_t - p, v_t - v, a_t - a)          [9]: m, m/s, m/s^2, world frame
 *   v_t = (p_t - p_t,prev) / dt                     the target's velocity by finite differences
 *   a_t = (v_t - v_t,prev) / dt                     and its acceleration
 *   a   = (v - v_prev) / dt                         the follower's acceleration from its velocity
 *
 * with dt = 1 / policy rate; p and v are the state estimate's position and velocity. The first
 * update after delta_s_init is the env's reset: target velocity and both accelerations are zero.
 * Plain C99 with no firmware header, so that it is tested on a PC against the env.
 */
#ifndef DELTA_S_H
#define DELTA_S_H

typedef struct {
    float dt;                 /* s, 1 / policy rate */
    int primed;               /* 0 until the first update */
    float prev_target[3];     /* m, the landing point at the previous update */
    float prev_target_vel[3]; /* m/s, its finite-difference velocity then */
    float prev_vel[3];        /* m/s, the follower's own velocity then */
} delta_s_t;

/* Start afresh (also after a gap in the updates: a difference over a missed tick is wrong). */
void delta_s_init(delta_s_t *d, float policy_hz);

/* One policy tick: target = the pad's landing point (where the follower's centre rests), pos and
 * vel = the follower's state estimate; writes the 9 values of Delta s to out. */
void delta_s_update(delta_s_t *d, const float target[3], const float pos[3], const float vel[3], float out[9]);

#endif /* DELTA_S_H */
