/* Time the exported policy on the machine it is built on: ns per morpholander_policy call.
 *
 *   cc -std=c99 -O2 -I runs/x examples/crazyflie_app/tools/bench_policy.c runs/x/policy.c -lm -o bench_policy
 *   ./bench_policy [calls [runs]]      (default 1000000 calls, 5 runs: prints each run and the minimum)
 *
 * The inputs cycle through 64 different Delta s, and every output feeds a checksum, so that the
 * compiler can neither hoist the call out of the loop nor drop it.
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "policy.h"

#define N_INPUTS 64

static double now_s(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

int main(int argc, char **argv)
{
    const long calls = argc > 1 ? atol(argv[1]) : 1000000L;
    const int runs = argc > 2 ? atoi(argv[2]) : 5;
    static float inputs[N_INPUTS][MORPHOLANDER_POLICY_OBS_SIZE];
    float out[MORPHOLANDER_POLICY_ACTION_SIZE];
    double best = 1e30, checksum = 0.0;

    srand(1);
    for (int i = 0; i < N_INPUTS; i++)
        for (int k = 0; k < MORPHOLANDER_POLICY_OBS_SIZE; k++)
            inputs[i][k] = 2.0f * ((float)rand() / (float)RAND_MAX) - 1.0f;
    for (int r = 0; r < runs; r++) {
        const double t0 = now_s();
        for (long c = 0; c < calls; c++) {
            morpholander_policy(inputs[c % N_INPUTS], out);
            checksum += (double)out[c % MORPHOLANDER_POLICY_ACTION_SIZE];
        }
        const double ns = 1e9 * (now_s() - t0) / (double)calls;
        best = ns < best ? ns : best;
        printf("run %d: %.1f ns per call\n", r, ns);
    }
    printf("min %.1f ns per call over %d runs of %ld calls (checksum %g)\n", best, runs, calls, checksum);
    return 0;
}
