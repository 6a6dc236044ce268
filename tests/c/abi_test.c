/* Exercises the C ABI through include/rollover.h, as a firmware would.
 * Prints one line per check result and, at the end, "fold <hex>": the XOR of the bits of
 * every command of every tick, which the Rust test compares with the Rust controller. */
#include "rollover.h"
#include <math.h>
#include <stdio.h>
#include <string.h>

static int failures = 0;
#define CHECK(cond, what) do { if (!(cond)) { printf("FAIL %s\n", what); failures++; } } while (0)

int main(void) {
    RolloverCommandFrame out;
    RolloverSensorFrame frame = { 0, 0, { -9.81f, 0.0f, 0.0f } };
    uint32_t counts[ROLLOVER_FAULT_KINDS];

    CHECK(rollover_muscles() == ROLLOVER_MUSCLES, "muscles");
    CHECK(rollover_tick(&frame, &out) == ROLLOVER_STATUS_ERR_NOT_INITIALIZED, "tick before init");
    CHECK(rollover_init(NULL) == ROLLOVER_STATUS_ERR_NULL, "init null");
    RolloverConfig bad = { 1, 0.02f, 0.02f, 0.0f, 25, 0, 4000 };
    CHECK(rollover_init(&bad) == ROLLOVER_STATUS_ERR_CONFIG, "init sigma 0");
    RolloverConfig frozen_one = { 1, 0.02f, 0.02f, 0.1f, 1, 0, 4000 };
    CHECK(rollover_init(&frozen_one) == ROLLOVER_STATUS_ERR_CONFIG, "init frozen_after_ticks 1");
    RolloverConfig config = { 1, 0.02f, 0.02f, 0.1f, 25, 0, 4000 };
    CHECK(rollover_init(&config) == ROLLOVER_STATUS_OK, "init");
    CHECK(rollover_tick(NULL, &out) == ROLLOVER_STATUS_ERR_NULL, "tick null frame");
    CHECK(rollover_tick(&frame, NULL) == ROLLOVER_STATUS_ERR_NULL, "tick null out");
    CHECK(rollover_fault_counters(counts, 2) == ROLLOVER_STATUS_ERR_BUFFER_TOO_SMALL, "short buffer");
    uint8_t chain[3] = { 2, 1, 2 };
    CHECK(rollover_request(ROLLOVER_REQUEST_EXECUTE, NULL, 3) == ROLLOVER_STATUS_ERR_NULL, "request null");
    CHECK(rollover_request(ROLLOVER_REQUEST_EXECUTE, chain, 3) == ROLLOVER_STATUS_ERR_REQUEST,
          "execute before consolidation");
    CHECK(rollover_request(99, NULL, 0) == ROLLOVER_STATUS_ERR_REQUEST, "unknown request");

    uint32_t fold = 0;
    for (uint32_t seq = 0; seq < 1000; seq++) {
        frame.seq = seq;
        /* on its 20 ms slot, except frame 700, 8 ms late */
        frame.time_us = (uint64_t)seq * 20000u + (seq == 700 ? 8000u : 0u);
        frame.gravity_head[0] = -9.81f;
        /* sensor-like noise along the head axis: theta is unchanged, the sensor not frozen */
        frame.gravity_head[2] = (float)(seq % 8) * 1e-3f;
        if (seq == 500) frame.gravity_head[0] = NAN;
        int32_t status = rollover_tick(&frame, &out);
        if (seq == 500 || seq == 700) {
            CHECK(status == (seq == 500 ? ROLLOVER_STATUS_FAULT_NON_FINITE : ROLLOVER_STATUS_FAULT_OVERRUN),
                  "fault status");
            CHECK(out.theta_rad == -1.0f, "fault frame theta");
            for (int i = 0; i < ROLLOVER_MUSCLES; i++) CHECK(out.activation[i] == 0.0f, "safe command");
        } else {
            CHECK(status == ROLLOVER_STATUS_OK, "tick status");
            CHECK(fabsf(out.theta_rad - 3.14159265f) < 1e-6f, "theta face up");
        }
        CHECK(out.seq == seq, "seq echoed");
        for (int i = 0; i < ROLLOVER_MUSCLES; i++) {
            uint32_t bits;
            CHECK(out.activation[i] >= 0.0f && out.activation[i] <= 1.0f, "command range");
            memcpy(&bits, &out.activation[i], sizeof bits);
            fold ^= bits + (uint32_t)i * 2654435761u + seq;
        }
    }
    CHECK(rollover_fault_counters(counts, ROLLOVER_FAULT_KINDS) == ROLLOVER_STATUS_OK, "counters");
    CHECK(counts[0] == 1 && counts[5] == 1 && counts[1] == 0 && counts[3] == 0 && counts[6] == 0,
          "counter values");
    CHECK(rollover_ticks() == 1000, "ticks");
    /* Issue 16: gravity along the head axis with a subnormal magnitude is axis-aligned
     * (status 3), not a made-up theta (1e-3 * |g_z| used to underflow to 0). */
    const float subnormal_z[3] = { 9.9e-44f, -1.4e-45f, 1e-40f };
    for (int k = 0; k < 3; k++) {
        frame.seq = 1000u + (uint32_t)k;
        frame.time_us = (uint64_t)frame.seq * 20000u;
        frame.gravity_head[0] = (k == 1) ? -0.0f : 0.0f;
        frame.gravity_head[1] = 0.0f;
        frame.gravity_head[2] = subnormal_z[k];
        CHECK(rollover_tick(&frame, &out) == ROLLOVER_STATUS_FAULT_AXIS_ALIGNED,
              "subnormal axial gravity is axis-aligned");
        CHECK(out.theta_rad == -1.0f, "subnormal axial gravity has no theta");
    }
    printf("failures %d\nfold %08x\n", failures, fold);
    return failures == 0 ? 0 : 1;
}
