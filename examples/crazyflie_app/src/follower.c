/* The follower's per-tick logic: see follower.h. */
#include <string.h>

#include "follower.h"
#include "policy.h"

void follower_init(follower_t *f)
{
    memset(f, 0, sizeof *f);
    delta_s_init(&f->delta, (float)MORPHOLANDER_POLICY_HZ);
}

int follower_packet(follower_t *f, const uint8_t *data, size_t length, uint32_t now_ms)
{
    if (length != PAD_PACKET_SIZE)
        return 0;
    if (data[0] == PAD_STOP) {
        if (f->following)
            f->stop_pending = 1;
        f->following = 0;
        return 1;
    }
    if (data[0] != PAD_FOLLOW)
        return 0;
    memcpy(f->target, data + 1, sizeof f->target);  /* both ends are little endian */
    if (!f->following)
        delta_s_init(&f->delta, (float)MORPHOLANDER_POLICY_HZ);  /* a new approach: no motion history */
    f->following = 1;
    f->stop_pending = 0;
    f->last_packet_ms = now_ms;
    return 1;
}

follower_action_t follower_tick(follower_t *f, uint32_t now_ms, const float pos[3], const float vel[3],
                                float velocity_setpoint[3])
{
    float ds[MORPHOLANDER_POLICY_OBS_SIZE];

    for (int k = 0; k < 3; k++)
        velocity_setpoint[k] = 0.0f;
    if (f->stop_pending) {
        f->stop_pending = 0;
        return FOLLOWER_HAND_BACK;
    }
    if (!f->following)
        return FOLLOWER_IDLE;
    const uint32_t age = now_ms - f->last_packet_ms;  /* unsigned: right across the tick counter's wrap */
    if (age > FOLLOWER_GIVE_UP_MS) {
        f->following = 0;
        return FOLLOWER_LAND;
    }
    if (age > FOLLOWER_STALE_MS) {
        delta_s_init(&f->delta, (float)MORPHOLANDER_POLICY_HZ);  /* differences across the gap would be wrong */
        return FOLLOWER_HOVER;
    }
    delta_s_update(&f->delta, f->target, pos, vel, ds);
    morpholander_policy(ds, velocity_setpoint);
    return FOLLOWER_FLY;
}
