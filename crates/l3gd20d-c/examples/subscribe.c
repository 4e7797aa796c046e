/*
 * subscribe.c: a C subscriber of the l3gd20d daemon, and a check of it.
 *
 *   cc -std=c11 -o subscribe subscribe.c $(pkg-config --cflags --libs l3gd20d) -lm -lpthread
 *   ./subscribe [SERVICE_PREFIX [COUNT]]
 *
 * Waits for the daemon (30 s), receives COUNT headings (default 200)
 * checking that the sequence numbers follow each other and the fields are
 * in range, waits for the start-up calibration to end, sets the heading a
 * quarter turn away and checks the next heading carries it, checks that
 * another thread is refused the handle, then asks for a re-calibration and
 * checks the headings say so. Exit status 0 when every check passed, 1 when
 * one failed, 2 on bad usage.
 */
#define _POSIX_C_SOURCE 200809L /* nanosleep */
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "l3gd20d.h"

#define TIMEOUT_MS 5000u

static const double PI = 3.14159265358979323846;

static int failures = 0;

#define CHECK(cond, ...)                              \
    do {                                              \
        if (!(cond)) {                                \
            fprintf(stderr, "subscribe: FAIL: ");     \
            fprintf(stderr, __VA_ARGS__);             \
            fputc('\n', stderr);                      \
            failures++;                               \
        }                                             \
    } while (0)

static double wrap(double a) {
    double w = fmod(a + PI, 2.0 * PI);
    if (w < 0) {
        w += 2.0 * PI;
    }
    return w - PI;
}

static int die(const char *what, int rc) {
    fprintf(stderr, "subscribe: FAIL: %s: %s (%s)\n", what, l3gd20d_strerror(rc), l3gd20d_last_error());
    return 1;
}

/* The stream so far: the last sequence number seen. */
struct stream {
    int have_last;
    uint64_t last;
    uint64_t received;
};

/* Receives one heading and checks it and its place in the sequence. */
static int next(l3gd20d_client *c, struct stream *s, l3gd20d_heading_v1 *out) {
    l3gd20d_heading_v1 h;
    int rc = l3gd20d_receive(c, TIMEOUT_MS, &h);
    if (rc != L3GD20D_OK) {
        return rc;
    }
    unsigned long long seq = (unsigned long long)h.sequence;
    if (s->have_last) {
        CHECK(h.sequence == s->last + 1, "sequence %llu after %llu", seq, (unsigned long long)s->last);
    }
    s->have_last = 1;
    s->last = h.sequence;
    s->received++;
    CHECK((h.flags & ~L3GD20D_FLAGS_KNOWN) == 0, "seq %llu: unknown flags 0x%x", seq, h.flags);
    CHECK(h.motion_state <= 3, "seq %llu: motion_state %u", seq, h.motion_state);
    CHECK(h.heading_rad >= -PI && h.heading_rad < PI, "seq %llu: heading_rad %f not in [-pi, pi)", seq,
          h.heading_rad);
    CHECK(isfinite(h.heading_unwrapped_rad) && isfinite(h.yaw_rate_rad_s), "seq %llu: non-finite heading or rate",
          seq);
    CHECK(h.heading_std_rad >= 0.0, "seq %llu: heading_std_rad %f", seq, h.heading_std_rad);
    CHECK(h.timestamp_ns > 0, "seq %llu: timestamp 0", seq);
    *out = h;
    return L3GD20D_OK;
}

static void *other_thread(void *arg) {
    l3gd20d_heading_v1 h;
    static int rc;
    rc = l3gd20d_receive((l3gd20d_client *)arg, 0, &h);
    return &rc;
}

int main(int argc, char **argv) {
    const char *prefix = argc > 1 ? argv[1] : "l3gd20d";
    long count = argc > 2 ? strtol(argv[2], NULL, 10) : 200;
    if (argc > 3 || count <= 0) {
        fprintf(stderr, "usage: subscribe [SERVICE_PREFIX [COUNT]]\n");
        return 2;
    }

    l3gd20d_client *c = NULL;
    int rc = L3GD20D_ERR_NO_DAEMON;
    for (int i = 0; i < 300 && rc == L3GD20D_ERR_NO_DAEMON; i++) {
        rc = l3gd20d_open(prefix, &c);
        if (rc == L3GD20D_ERR_NO_DAEMON) {
            struct timespec ts = {0, 100 * 1000 * 1000};
            nanosleep(&ts, NULL);
        }
    }
    if (rc != L3GD20D_OK) {
        return die("l3gd20d_open", rc);
    }

    struct stream s = {0, 0, 0};
    l3gd20d_heading_v1 h;
    for (long i = 0; i < count; i++) {
        if ((rc = next(c, &s, &h)) != L3GD20D_OK) {
            return die("l3gd20d_receive", rc);
        }
    }
    /* The start-up calibration: 30 s of headings at the fastest ODR at most. */
    for (int i = 0; (h.flags & L3GD20D_FLAG_CALIBRATING) && i < 30 * 800; i++) {
        if ((rc = next(c, &s, &h)) != L3GD20D_OK) {
            return die("l3gd20d_receive", rc);
        }
    }
    CHECK(!(h.flags & L3GD20D_FLAG_CALIBRATING), "still calibrating after %llu headings",
          (unsigned long long)s.received);

    l3gd20d_status_v2 st;
    if ((rc = l3gd20d_latest_status(c, TIMEOUT_MS, &st)) != L3GD20D_OK) {
        return die("l3gd20d_latest_status", rc);
    }
    CHECK(st.state <= 5, "status state %u", st.state);
    CHECK(st.nominal_rate_hz > 0.0, "status nominal rate %f", st.nominal_rate_hz);
    CHECK(st.published > 0, "status counts %llu published headings", (unsigned long long)st.published);
    CHECK(st.degraded_text[L3GD20D_DEGRADED_TEXT_LEN - 1] == 0, "degraded_text not NUL-terminated");
    /* Every sample the chip produced: published, or lost by cause. */
    printf("subscribe: published %llu, lost overrun %llu bus %llu stall %llu dropped %llu; "
           "degraded reasons 0x%x \"%s\"\n",
           (unsigned long long)st.published, (unsigned long long)st.lost_overrun,
           (unsigned long long)st.lost_bus, (unsigned long long)st.lost_stall,
           (unsigned long long)st.dropped, st.degraded_reasons, (const char *)st.degraded_text);

    double target = wrap(h.heading_rad + PI / 2.0);
    if ((rc = l3gd20d_set_heading(c, target, TIMEOUT_MS, &st)) != L3GD20D_OK) {
        return die("l3gd20d_set_heading", rc);
    }
    /* Headings after the one the answer names carry the new value. */
    do {
        if ((rc = next(c, &s, &h)) != L3GD20D_OK) {
            return die("l3gd20d_receive", rc);
        }
    } while (h.sequence <= st.heading_sequence);
    double off = fabs(wrap(h.heading_rad - target));
    CHECK(off < 0.1, "seq %llu: heading %f rad, %f rad from the one set (%f)", (unsigned long long)h.sequence,
          h.heading_rad, off, target);
    printf("subscribe: set heading %.4f rad, seq %llu reads %.4f rad\n", target, (unsigned long long)h.sequence,
           h.heading_rad);

    /* The handle is this thread's: another thread is refused. */
    pthread_t t;
    void *res = NULL;
    if (pthread_create(&t, NULL, other_thread, c) == 0 && pthread_join(t, &res) == 0) {
        CHECK(*(int *)res == L3GD20D_ERR_WRONG_THREAD, "another thread's receive returned %d", *(int *)res);
    } else {
        CHECK(0, "cannot start a thread");
    }

    if ((rc = l3gd20d_recalibrate(c, TIMEOUT_MS, &st)) != L3GD20D_OK) {
        return die("l3gd20d_recalibrate", rc);
    }
    do {
        if ((rc = next(c, &s, &h)) != L3GD20D_OK) {
            return die("l3gd20d_receive", rc);
        }
    } while (h.sequence <= st.heading_sequence);
    CHECK(h.flags & L3GD20D_FLAG_CALIBRATING, "seq %llu after the re-calibration request: flags 0x%x",
          (unsigned long long)h.sequence, h.flags);

    l3gd20d_sequence_stats stats;
    if ((rc = l3gd20d_sequence_stats_get(c, &stats)) != L3GD20D_OK) {
        return die("l3gd20d_sequence_stats_get", rc);
    }
    CHECK(stats.received == s.received, "stats say %llu received, we counted %llu",
          (unsigned long long)stats.received, (unsigned long long)s.received);
    CHECK(stats.gaps == 0 && stats.restarts == 0, "gaps %llu, restarts %llu", (unsigned long long)stats.gaps,
          (unsigned long long)stats.restarts);
    l3gd20d_close(c);

    printf("subscribe: %s: %llu headings, %d failed checks\n", failures ? "FAIL" : "PASS",
           (unsigned long long)s.received, failures);
    return failures ? 1 : 0;
}
