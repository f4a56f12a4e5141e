/* The morpholander follower as a Crazyflie app: every policy tick (20 ms at 50 Hz) it reads the
 * state estimate, takes the pad's landing point from the app channel, forms Delta s, runs the
 * exported policy and sends the velocity set-point through the commander (see README.md).
 *
 * This file needs the Crazyflie firmware's headers and is built only by the firmware's
 * out-of-tree build; the logic it calls (follower.c, delta_s.c, policy.c) is plain C, tested
 * on a PC.
 */
#include <stdbool.h>
#include <stdint.h>
#include <string.h>

#include "app.h"
#include "app_channel.h"
#include "commander.h"
#include "crtp_commander_high_level.h"
#include "debug.h"
#include "log.h"

#include "FreeRTOS.h"
#include "task.h"

#include "follower.h"
#include "policy.h"

#define DEBUG_MODULE "MORPHOLANDER"

#if 1000 % MORPHOLANDER_POLICY_HZ != 0
#error "the policy rate must divide 1000 Hz: the loop period is a whole number of 1 ms ticks"
#endif

/* The radio's own priority: a set-point from the PC is accepted too, so do not stream any while
 * the app follows (take over with a PAD_STOP packet; cflib's cf.loc.send_emergency_stop() stops
 * the motors whatever the priority). */
#define SETPOINT_PRIORITY COMMANDER_PRIORITY_CRTP
#define LAND_SPEED 0.3f  /* m/s, the descent after a lost pad link */

static void send_velocity(const float v[3])
{
    setpoint_t setpoint;
    memset(&setpoint, 0, sizeof setpoint);  /* every other axis disabled */
    setpoint.mode.x = modeVelocity;
    setpoint.mode.y = modeVelocity;
    setpoint.mode.z = modeVelocity;
    setpoint.velocity.x = v[0];
    setpoint.velocity.y = v[1];
    setpoint.velocity.z = v[2];
    setpoint.velocity_body = false;  /* world frame, as in training and cflib's velocity world set-point */
    setpoint.mode.yaw = modeVelocity;
    setpoint.attitudeRate.yaw = 0.0f;  /* the policy does not steer yaw */
    commanderSetSetpoint(&setpoint, SETPOINT_PRIORITY);
}

void appMain(void)
{
    static follower_t follower;  /* static: off the app task's small stack */
    uint8_t packet[APPCHANNEL_MTU];
    float pos[3], vel[3], setpoint[3];
    const logVarId_t ids[6] = {
        logGetVarId("stateEstimate", "x"), logGetVarId("stateEstimate", "y"), logGetVarId("stateEstimate", "z"),
        logGetVarId("stateEstimate", "vx"), logGetVarId("stateEstimate", "vy"), logGetVarId("stateEstimate", "vz"),
    };

    follower_init(&follower);
    DEBUG_PRINT("follower policy at %d Hz, waiting for pad packets\n", MORPHOLANDER_POLICY_HZ);
    TickType_t wake = xTaskGetTickCount();
    while (1) {
        /* a fixed period, not a fixed sleep: Delta s's differences assume dt = 1 / policy rate */
        vTaskDelayUntil(&wake, M2T(1000 / MORPHOLANDER_POLICY_HZ));
        const uint32_t now = T2M(xTaskGetTickCount());
        size_t length;
        while ((length = appchannelReceiveDataPacket(packet, sizeof packet, 0)) > 0)
            follower_packet(&follower, packet, length, now);
        for (int k = 0; k < 3; k++) {
            pos[k] = logGetFloat(ids[k]);
            vel[k] = logGetFloat(ids[3 + k]);
        }
        switch (follower_tick(&follower, now, pos, vel, setpoint)) {
        case FOLLOWER_FLY:
        case FOLLOWER_HOVER:
            send_velocity(setpoint);
            break;
        case FOLLOWER_HAND_BACK:
            /* plan first (the stopped planner starts from the current estimate), then lower our
             * priority: the high-level commander holds the position until the PC commands it */
            crtpCommanderHighLevelGoTo(0.0f, 0.0f, 0.0f, 0.0f, 1.0f, true);
            commanderRelaxPriority();
            DEBUG_PRINT("stopped following: holding position\n");
            break;
        case FOLLOWER_LAND:
            crtpCommanderHighLevelLandWithVelocity(0.0f, LAND_SPEED, false);
            commanderRelaxPriority();
            DEBUG_PRINT("no pad packet for %d ms: landing\n", FOLLOWER_GIVE_UP_MS);
            break;
        case FOLLOWER_IDLE:
            break;
        }
    }
}
