/* The follower's logic at each policy tick, without the firmware: the pad packets from the radio,
 * their timeouts, Delta s and the policy. main.c does the firmware's side (state estimate, app
 * channel, commander); this file and delta_s.c are plain C99, tested on a PC
 * (tests/test_export_c.py).
 *
 * Pad packet (app channel, 13 bytes, little endian): uint8 command, then float32 x, y, z (m,
 * world frame): the landing point, where the follower's centre comes to rest on its pad (the
 * pad's top centre raised by the follower's half height, the env's `landing_points`).
 *   PAD_FOLLOW  fly to (x, y, z) with the policy; send one every tick (50 Hz) while following
 *   PAD_STOP    stop following: hold the position with the high-level commander
 */
#ifndef FOLLOWER_H
#define FOLLOWER_H

#include <stddef.h>
#include <stdint.h>

#include "delta_s.h"

#define PAD_STOP 0
#define PAD_FOLLOW 1
#define PAD_PACKET_SIZE 13

#define FOLLOWER_STALE_MS 100    /* no pad packet for this long: hover in place (zero velocity) */
#define FOLLOWER_GIVE_UP_MS 1000 /* and for this long: land with the high-level commander */

typedef enum {
    FOLLOWER_IDLE,      /* not following: send nothing */
    FOLLOWER_FLY,       /* send the policy's velocity set-point */
    FOLLOWER_HOVER,     /* send a zero velocity set-point: the pad's state is stale */
    FOLLOWER_HAND_BACK, /* once after PAD_STOP: hold the position, hand the commander back */
    FOLLOWER_LAND,      /* once after FOLLOWER_GIVE_UP_MS without a pad packet: land, hand back */
} follower_action_t;

typedef struct {
    delta_s_t delta;
    float target[3];          /* m, the latest landing point */
    uint32_t last_packet_ms;  /* when the latest PAD_FOLLOW came */
    int following;            /* a PAD_FOLLOW came and no PAD_STOP or give-up since */
    int stop_pending;         /* a PAD_STOP came while following */
} follower_t;

void follower_init(follower_t *f);

/* One app channel packet of `length` bytes that came at now_ms; a packet of another size or an
 * unknown command is ignored (returns 0), a pad packet returns 1. */
int follower_packet(follower_t *f, const uint8_t *data, size_t length, uint32_t now_ms);

/* The tick at now_ms with the state estimate (pos, vel: m, m/s, world frame): what to do, and the
 * velocity set-point (m/s, world frame) for FOLLOWER_FLY and FOLLOWER_HOVER. */
follower_action_t follower_tick(follower_t *f, uint32_t now_ms, const float pos[3], const float vel[3],
                                float velocity_setpoint[3]);

#endif /* FOLLOWER_H */
