/*
 * direction_sub: print every stereonav decision (Direction) it receives, from C, with
 * zenoh-pico as the Zenoh client. The message format is docs/messages.md; the decoder is
 * stereonav_direction.h (libc only).
 *
 *   direction_sub [-e tcp/ROUTER:7447] [-k stereonav/ROBOT/direction] [-n COUNT] [-j]
 *   direction_sub -d FILE...     decode msgpack payload files instead (the golden vectors)
 *   direction_sub -b             decode payloads from stdin, each one preceded by its length
 *                                (4 bytes, big-endian), until end of input
 *
 * One line per message, as `stereonav echo` prints it (-j: one JSON object with the message's
 * own field names). A rejected payload is one line on stderr (-j: a JSON object
 * {"rejected": REASON, "detail": ...} on stdout). Exit: 0; 1 if the session cannot open (or,
 * decoding files, if one was rejected); 2 for bad arguments or an unreadable file.
 *
 * Licence: Apache-2.0, like stereonav.
 */
#define _POSIX_C_SOURCE 200809L /* getopt, with -std=c11 */
#include <errno.h>
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <zenoh-pico.h>

#include "stereonav_direction.h"

static bool json_out = false;

/* A double as the shortest text that reads back as the same double ("0.1", not
 * "0.10000000000000001"), always with a '.' or an exponent, as JSON floats are written. */
static void print_double(double x) {
    char text[40];
    for (int digits = 15; digits <= 17; digits++) {
        snprintf(text, sizeof text, "%.*g", digits, x);
        if (strtod(text, NULL) == x) break;
    }
    printf("%s%s", text, strpbrk(text, ".e") ? "" : ".0");
}

static void print_json_string(sn_str_t s) {
    putchar('"');
    for (size_t k = 0; k < s.len; k++) {
        unsigned char ch = (unsigned char)s.ptr[k];
        if (ch == '"' || ch == '\\') printf("\\%c", ch);
        else if (ch < 0x20) printf("\\u%04x", ch);
        else putchar(ch); /* UTF-8 (the decoder checked it) passes through */
    }
    putchar('"');
}

static void print_direction(const sn_direction_t *d) {
    if (!json_out) { /* the line of `stereonav echo` */
        printf("%-12.*s %6" PRIu64 " %-8.*s %+6.1f deg back %4.2f %7.1f ms", (int)d->robot.len,
               d->robot.ptr, d->seq, (int)d->action.len, d->action.ptr, d->angle_deg,
               d->backward, d->latency_ms);
        if (d->stale) printf("  STALE %.*s", (int)d->reason.len, d->reason.ptr);
        putchar('\n');
        return;
    }
    printf("{\"v\":1,\"robot\":");
    print_json_string(d->robot);
    /* stamp_ns stays an integer: a double would round it (it is above 2^53) */
    printf(",\"seq\":%" PRIu64 ",\"stamp_ns\":%" PRIu64 ",\"angle_deg\":", d->seq, d->stamp_ns);
    print_double(d->angle_deg);
    printf(",\"backward\":");
    print_double(d->backward);
    printf(",\"action\":");
    print_json_string(d->action);
    printf(",\"inputs\":{\"left_pct\":");
    print_double(d->left_pct);
    printf(",\"center_pct\":");
    print_double(d->center_pct);
    printf(",\"right_pct\":");
    print_double(d->right_pct);
    printf("},\"latency_ms\":");
    print_double(d->latency_ms);
    printf(",\"stale\":%s,\"reason\":", d->stale ? "true" : "false");
    print_json_string(d->reason);
    printf("}\n");
}

static void print_rejected(const char *source, const char *reason, const char *detail) {
    if (json_out) {
        sn_str_t r = {reason, strlen(reason)}, t = {detail, strlen(detail)},
                 s = {source, strlen(source)};
        printf("{\"rejected\":");
        print_json_string(r);
        printf(",\"detail\":");
        print_json_string(t);
        printf(",\"source\":");
        print_json_string(s);
        printf("}\n");
    } else {
        fprintf(stderr, "direction_sub: bad direction from %s: %s [%s]\n", source, detail, reason);
    }
}

/* Decode and print one payload; true if it was a valid Direction. */
static bool handle(const uint8_t *payload, size_t len, const char *source) {
    sn_direction_t d;
    char detail[SN_DETAIL_SIZE];
    const char *reason = sn_decode_direction(payload, len, &d, detail);
    if (reason != NULL) {
        print_rejected(source, reason, detail);
        return false;
    }
    print_direction(&d);
    return true;
}

/* -------------------------------------------------------------- offline: files, stdin */

static int decode_files(int count, char **paths) {
    static uint8_t buf[SN_DIRECTION_PAYLOAD_LIMIT + 1]; /* one more: too_large shows */
    int status = 0;
    for (int k = 0; k < count; k++) {
        FILE *f = fopen(paths[k], "rb");
        if (f == NULL) {
            fprintf(stderr, "direction_sub: %s: %s\n", paths[k], strerror(errno));
            return 2;
        }
        size_t len = fread(buf, 1, sizeof buf, f);
        fclose(f);
        if (!handle(buf, len, paths[k])) status = 1;
    }
    return status;
}

static int decode_stream(void) {
    static uint8_t buf[1 << 20];
    uint8_t head[4];
    char source[32];
    for (unsigned long n = 0; fread(head, 1, 4, stdin) == 4; n++) {
        size_t len = (size_t)sn_be(head, 4);
        if (len > sizeof buf || fread(buf, 1, len, stdin) != len) {
            fprintf(stderr, "direction_sub: stdin: payload %lu is cut short or above 1 MiB\n", n);
            return 2;
        }
        snprintf(source, sizeof source, "stdin #%lu", n);
        handle(buf, len, source);
    }
    return 0;
}

/* -------------------------------------------------------------- live: zenoh-pico */

/* The robot chunk of stereonav/<robot>/direction equals the payload's robot field
 * (docs/messages.md section 1). */
static bool robot_matches_key(const sn_direction_t *d, const char *key, size_t key_len) {
    const char *prefix = "stereonav/";
    size_t n = strlen(prefix);
    return key_len > n + d->robot.len && memcmp(key, prefix, n) == 0 &&
           memcmp(key + n, d->robot.ptr, d->robot.len) == 0 && key[n + d->robot.len] == '/';
}

static int subscribe(const char *endpoint, const char *key, long count) {
    z_owned_config_t config;
    z_config_default(&config); /* client mode */
    if (endpoint != NULL) zp_config_insert(z_loan_mut(config), Z_CONFIG_CONNECT_KEY, endpoint);
    z_owned_session_t session;
    if (z_open(&session, z_move(config), NULL) < 0) {
        fprintf(stderr, "direction_sub: cannot open a session to %s (is a router running?)\n",
                endpoint ? endpoint : "a router found by scouting");
        return 1;
    }
    z_view_keyexpr_t ke;
    if (z_view_keyexpr_from_str(&ke, key) < 0) {
        fprintf(stderr, "direction_sub: '%s' is not a key expression\n", key);
        z_drop(z_move(session));
        return 2;
    }
    /* A ring channel keeps the newest samples and drops the oldest when this program falls
     * behind: an old direction must never steer. Samples are read in this thread. */
    z_owned_closure_sample_t closure;
    z_owned_ring_handler_sample_t ring;
    z_ring_channel_sample_new(&closure, &ring, 16);
    z_owned_subscriber_t sub;
    if (z_declare_subscriber(z_loan(session), &sub, z_loan(ke), z_move(closure), NULL) < 0) {
        fprintf(stderr, "direction_sub: cannot subscribe to %s\n", key);
        z_drop(z_move(ring));
        z_drop(z_move(session));
        return 1;
    }
    fprintf(stderr, "direction_sub: subscribed to %s\n", key);

    long seen = 0;
    z_owned_sample_t sample;
    while ((count == 0 || seen < count) && z_recv(z_loan(ring), &sample) == Z_OK) {
        const z_loaned_sample_t *s = z_loan(sample);
        z_view_string_t kv;
        z_keyexpr_as_view_string(z_sample_keyexpr(s), &kv);
        char source[256];
        snprintf(source, sizeof source, "%.*s", (int)z_string_len(z_loan(kv)),
                 z_string_data(z_loan(kv)));
        const z_loaned_bytes_t *payload = z_sample_payload(s);
        size_t len = z_bytes_len(payload);
        if (len > SN_DIRECTION_PAYLOAD_LIMIT) { /* rejected before copying anything */
            char detail[SN_DETAIL_SIZE];
            snprintf(detail, sizeof detail, "payload of %zu bytes exceeds the limit %d", len,
                     SN_DIRECTION_PAYLOAD_LIMIT);
            print_rejected(source, "too_large", detail);
        } else {
            z_owned_slice_t bytes; /* the payload in one piece (it may arrive in fragments) */
            if (z_bytes_to_slice(payload, &bytes) < 0) {
                fprintf(stderr, "direction_sub: out of memory for a payload from %s\n", source);
                z_drop(z_move(sample));
                continue;
            }
            const uint8_t *data = z_slice_data(z_loan(bytes));
            sn_direction_t d;
            char detail[SN_DETAIL_SIZE];
            const char *reason = sn_decode_direction(data, len, &d, detail);
            if (reason == NULL && !robot_matches_key(&d, source, strlen(source))) {
                reason = "bad_field";
                snprintf(detail, sizeof detail, "field 'robot' is not the robot of the key");
            }
            if (reason != NULL) {
                print_rejected(source, reason, detail);
            } else {
                print_direction(&d);
                seen++;
            }
            z_drop(z_move(bytes));
        }
        z_drop(z_move(sample));
    }
    z_drop(z_move(sub));
    z_drop(z_move(ring));
    z_drop(z_move(session));
    return 0;
}

static int usage(const char *why) {
    fprintf(stderr,
            "direction_sub: %s\n"
            "usage: direction_sub [-e ENDPOINT] [-k KEY] [-n COUNT] [-j]\n"
            "       direction_sub [-j] -d FILE...    decode payload files\n"
            "       direction_sub [-j] -b            decode length-prefixed payloads on stdin\n",
            why);
    return 2;
}

int main(int argc, char **argv) {
    const char *endpoint = NULL;
    const char *key = "stereonav/*/direction";
    long count = 0;
    bool files = false, stream = false;
    int opt;
    setvbuf(stdout, NULL, _IOLBF, 0); /* one line at a time, also into a pipe or a file */
    while ((opt = getopt(argc, argv, "e:k:n:jdb")) != -1) {
        switch (opt) {
            case 'e': endpoint = optarg; break;
            case 'k': key = optarg; break;
            case 'n': {
                char *end;
                count = strtol(optarg, &end, 10);
                if (*end != '\0' || count < 1) return usage("-n COUNT must be an integer >= 1");
                break;
            }
            case 'j': json_out = true; break;
            case 'd': files = true; break;
            case 'b': stream = true; break;
            default: return usage("unknown option");
        }
    }
    if (files) return optind < argc ? decode_files(argc - optind, argv + optind)
                                    : usage("-d needs at least one FILE");
    if (optind < argc) return usage("unexpected argument (files need -d)");
    if (stream) return decode_stream();
    return subscribe(endpoint, key, count);
}
