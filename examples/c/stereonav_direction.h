/*
 * stereonav_direction.h: decode a stereonav Direction message (docs/messages.md) from its
 * msgpack payload. One header, C11 and libc only, no allocation: the strings of the result
 * point into the payload, so keep the payload while you use them.
 *
 *     sn_direction_t d;
 *     char detail[SN_DETAIL_SIZE];
 *     const char *reason = sn_decode_direction(payload, len, &d, detail);
 *     if (reason != NULL) { count and log the rejection: reason is e.g. "bad_field" }
 *
 * It accepts and rejects exactly what stereonav's Python decoder does
 * (stereonav.common.wire.messages.decode_direction), with the same reason keys, so counters
 * compare: the test suite feeds both thousands of mutated payloads (tests/examples/).
 * In short: the whole payload must be one well-formed msgpack value first (strict UTF-8 in
 * every string, at most 1024 nested containers, no array or map as a map key, no ext type
 * code below 0 but valid timestamps (-1)), then the fields are checked in the order of the
 * spec. Unknown fields of any
 * type are ignored; a nil field counts as absent.
 *
 * Licence: Apache-2.0, like stereonav. Copy it.
 */
#ifndef STEREONAV_DIRECTION_H
#define STEREONAV_DIRECTION_H

#include <math.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#define SN_DIRECTION_PAYLOAD_LIMIT 65536 /* bytes; larger payloads are "too_large" */
#define SN_MAX_DEPTH 1024                /* nested containers, as msgpack-python allows */
#define SN_DETAIL_SIZE 160

typedef struct {
    const char *ptr; /* UTF-8, not NUL-terminated */
    size_t len;      /* bytes */
} sn_str_t;

typedef struct {
    sn_str_t robot;
    uint64_t seq;
    uint64_t stamp_ns; /* above 2^53: never pass it through a double */
    double angle_deg;  /* -180..180, negative = left */
    double backward;   /* 0..1 */
    sn_str_t action;   /* forward | left | right | backward | stop */
    double left_pct, center_pct, right_pct;
    double latency_ms;
    bool stale;      /* true only on the fail-safe stop */
    sn_str_t reason; /* "" unless given */
} sn_direction_t;

/* ------------------------------------------------------------------ msgpack values */

enum { SN_NIL, SN_BOOL, SN_UINT, SN_NEGINT, SN_FLOAT, SN_STR, SN_BIN, SN_ARRAY, SN_MAP, SN_EXT };

typedef struct {
    int type;
    bool b;
    uint64_t u;         /* SN_UINT */
    int64_t i;          /* SN_NEGINT (always < 0) */
    double f;           /* SN_FLOAT (float32 widened) */
    const uint8_t *ptr; /* STR/BIN/EXT: the bytes; ARRAY/MAP: the first element */
    uint32_t len;       /* STR/BIN/EXT: bytes; ARRAY: items; MAP: key/value pairs */
    int8_t ext_type;
} sn_value_t;

static uint64_t sn_be(const uint8_t *p, int n) {
    uint64_t v = 0;
    for (int k = 0; k < n; k++) v = (v << 8) | p[k];
    return v;
}

/* Read one value's header at *p (a container's elements are not read): 0, -1 if the
 * bytes end early, -2 for the type byte 0xc1 (never used). */
static int sn_read(const uint8_t **p, const uint8_t *end, sn_value_t *v) {
    const uint8_t *q = *p;
    if (q >= end) return -1;
    uint8_t t = *q++;
    int n = 0;        /* bytes of a length or number after the type byte */
    int kind = -1;    /* STR/BIN/EXT/ARRAY/MAP with a length field of n bytes */
    memset(v, 0, sizeof *v);
    if (t <= 0x7f) { v->type = SN_UINT; v->u = t; }
    else if (t >= 0xe0) { v->type = SN_NEGINT; v->i = (int8_t)t; }
    else if (t <= 0x8f) { v->type = SN_MAP; v->len = t & 0x0f; }
    else if (t <= 0x9f) { v->type = SN_ARRAY; v->len = t & 0x0f; }
    else if (t <= 0xbf) { v->type = SN_STR; v->len = t & 0x1f; }
    else switch (t) {
        case 0xc0: v->type = SN_NIL; break;
        case 0xc2: case 0xc3: v->type = SN_BOOL; v->b = (t == 0xc3); break;
        case 0xc4: case 0xc5: case 0xc6: kind = SN_BIN; n = 1 << (t - 0xc4); break;
        case 0xc7: case 0xc8: case 0xc9: kind = SN_EXT; n = 1 << (t - 0xc7); break;
        case 0xca: case 0xcb: {
            n = (t == 0xca) ? 4 : 8;
            if (end - q < n) return -1;
            uint64_t bits = sn_be(q, n);
            v->type = SN_FLOAT;
            if (n == 4) { uint32_t b32 = (uint32_t)bits; float f; memcpy(&f, &b32, 4); v->f = f; }
            else memcpy(&v->f, &bits, 8);
            q += n;
            break;
        }
        case 0xcc: case 0xcd: case 0xce: case 0xcf:
            n = 1 << (t - 0xcc);
            if (end - q < n) return -1;
            v->type = SN_UINT; v->u = sn_be(q, n); q += n;
            break;
        case 0xd0: case 0xd1: case 0xd2: case 0xd3: {
            n = 1 << (t - 0xd0);
            if (end - q < n) return -1;
            uint64_t raw = sn_be(q, n);
            int64_t s; /* sign-extend from n bytes */
            if (n == 8) memcpy(&s, &raw, 8);
            else s = (int64_t)(raw ^ (1ULL << (8 * n - 1))) - (int64_t)(1ULL << (8 * n - 1));
            if (s >= 0) { v->type = SN_UINT; v->u = (uint64_t)s; }
            else { v->type = SN_NEGINT; v->i = s; }
            q += n;
            break;
        }
        case 0xd4: case 0xd5: case 0xd6: case 0xd7: case 0xd8: /* fixext 1..16 */
            if (end - q < 1) return -1;
            v->type = SN_EXT; v->len = 1u << (t - 0xd4); v->ext_type = (int8_t)*q++;
            break;
        case 0xd9: case 0xda: case 0xdb: kind = SN_STR; n = 1 << (t - 0xd9); break;
        case 0xdc: case 0xdd: kind = SN_ARRAY; n = 2 << (t - 0xdc); break;
        case 0xde: case 0xdf: kind = SN_MAP; n = 2 << (t - 0xde); break;
        default: return -2; /* 0xc1 */
    }
    if (kind >= 0) {
        if (end - q < n) return -1;
        v->type = kind; v->len = (uint32_t)sn_be(q, n); q += n;
        if (kind == SN_EXT) {
            if (end - q < 1) return -1;
            v->ext_type = (int8_t)*q++;
        }
    }
    if (v->type == SN_STR || v->type == SN_BIN || v->type == SN_EXT) {
        if ((uint64_t)(end - q) < v->len) return -1;
        v->ptr = q;
        q += v->len;
    } else if (v->type == SN_ARRAY || v->type == SN_MAP) {
        /* every element takes at least one byte: a longer count cannot be complete */
        if ((uint64_t)(end - q) < (uint64_t)v->len * (v->type == SN_MAP ? 2 : 1)) return -1;
        v->ptr = q;
    }
    *p = q;
    return 0;
}

/* Strict UTF-8 (as Python decodes it): no overlong forms, no surrogates, <= U+10FFFF.
 * Returns the number of code points, or -1. */
static long sn_utf8_chars(const uint8_t *s, size_t len) {
    long chars = 0;
    size_t k = 0;
    while (k < len) {
        uint8_t c = s[k];
        size_t more;
        uint32_t cp, min;
        if (c < 0x80) { k++; chars++; continue; }
        if (c >= 0xc2 && c <= 0xdf) { more = 1; cp = c & 0x1f; min = 0x80; }
        else if (c >= 0xe0 && c <= 0xef) { more = 2; cp = c & 0x0f; min = 0x800; }
        else if (c >= 0xf0 && c <= 0xf4) { more = 3; cp = c & 0x07; min = 0x10000; }
        else return -1;
        if (len - k <= more) return -1;
        for (size_t j = 1; j <= more; j++) {
            if ((s[k + j] & 0xc0) != 0x80) return -1;
            cp = (cp << 6) | (s[k + j] & 0x3f);
        }
        if (cp < min || cp > 0x10ffff || (cp >= 0xd800 && cp <= 0xdfff)) return -1;
        k += more + 1;
        chars++;
    }
    return chars;
}

/* The payload is exactly one msgpack value that msgpack-python would unpack (with
 * raw=False, strict_map_key=False, timestamp=0). NULL if so, else what is wrong. */
static const char *sn_check_msgpack(const uint8_t *p, const uint8_t *end) {
    /* items still to read in each open container (a map counts keys and values); sn_read
     * checked that they fit in the bytes left, so in 32 bits for any payload under 2 GiB */
    struct { uint32_t left; bool is_map; } stack[SN_MAX_DEPTH];
    int top = 0;
    do {
        bool is_key = top > 0 && stack[top - 1].is_map && stack[top - 1].left % 2 == 0;
        sn_value_t v;
        int got = sn_read(&p, end, &v);
        if (got < 0) return got == -1 ? "incomplete input" : "invalid msgpack type byte";
        if (v.type == SN_ARRAY || v.type == SN_MAP) {
            if (is_key) return "an array or map as a map key";
            if (top >= SN_MAX_DEPTH) return "nested too deeply";
            if (v.len > 0) {
                stack[top].left = v.len * (v.type == SN_MAP ? 2u : 1u);
                stack[top].is_map = (v.type == SN_MAP);
                top++;
                continue; /* read its elements */
            }
        } else if (v.type == SN_STR) {
            if (sn_utf8_chars(v.ptr, v.len) < 0) return "a string that is not UTF-8";
        } else if (v.type == SN_EXT && v.ext_type < -1) { /* -128..-2: reserved */
            return "an ext type code below 0 (other than -1)";
        } else if (v.type == SN_EXT && v.ext_type == -1) { /* msgpack timestamp */
            uint64_t nsec;
            if (v.len == 4) nsec = 0;
            else if (v.len == 8) nsec = sn_be(v.ptr, 8) >> 34;
            else if (v.len == 12) nsec = sn_be(v.ptr, 4);
            else return "invalid timestamp length";
            if (nsec > 999999999) return "invalid timestamp nanoseconds";
        }
        /* one value complete: close every container it completes */
        while (top > 0 && --stack[top - 1].left == 0) top--;
    } while (top > 0);
    return p == end ? NULL : "extra data after the value";
}

/* Skip one (already checked) value, elements included. */
static void sn_skip(const uint8_t **p, const uint8_t *end) {
    uint64_t left = 1;
    while (left > 0) {
        sn_value_t v;
        sn_read(p, end, &v);
        left--;
        if (v.type == SN_ARRAY) left += v.len;
        else if (v.type == SN_MAP) left += 2 * (uint64_t)v.len;
    }
}

/* The value of key `name` in a checked map; false if absent or nil. Later duplicates win,
 * as in a Python dict. */
static bool sn_find(const sn_value_t *map, const uint8_t *end, const char *name,
                    sn_value_t *out) {
    const uint8_t *p = map->ptr;
    size_t name_len = strlen(name);
    bool found = false;
    for (uint32_t k = 0; k < map->len; k++) {
        sn_value_t key;
        sn_read(&p, end, &key);
        bool match = key.type == SN_STR && key.len == name_len &&
                     memcmp(key.ptr, name, name_len) == 0;
        const uint8_t *at = p;
        sn_skip(&p, end);
        if (match) {
            sn_read(&at, end, out);
            found = out->type != SN_NIL;
        }
    }
    return found;
}

/* ------------------------------------------------------------------ fields */

typedef struct {
    const uint8_t *end;
    char *detail;
    const char *where; /* "" or "inputs: " */
} sn_ctx_t;

static const char *sn_fail(sn_ctx_t *c, const char *reason, const char *fmt, ...) {
    va_list ap;
    size_t n = (size_t)snprintf(c->detail, SN_DETAIL_SIZE, "%s", c->where);
    va_start(ap, fmt);
    if (n < SN_DETAIL_SIZE) vsnprintf(c->detail + n, SN_DETAIL_SIZE - n, fmt, ap);
    va_end(ap);
    return reason;
}

#define SN_TRY(expr) do { const char *sn_r_ = (expr); if (sn_r_) return sn_r_; } while (0)

static const char *sn_int(sn_ctx_t *c, const sn_value_t *m, const char *name, uint64_t *out) {
    sn_value_t v;
    if (!sn_find(m, c->end, name, &v)) return sn_fail(c, "missing_field", "missing field '%s'", name);
    if (v.type == SN_NEGINT || (v.type == SN_UINT && v.u > (uint64_t)INT64_MAX))
        return sn_fail(c, "bad_field", "field '%s' is outside 0..2^63-1", name);
    if (v.type != SN_UINT) return sn_fail(c, "bad_field", "field '%s' must be an integer", name);
    *out = v.u;
    return NULL;
}

/* A number: integer, float32 or float64, finite, lo <= x <= hi (floats, like Python). */
static const char *sn_number(sn_ctx_t *c, const sn_value_t *m, const char *name, double lo,
                             double hi, double *out) {
    sn_value_t v;
    if (!sn_find(m, c->end, name, &v)) return sn_fail(c, "missing_field", "missing field '%s'", name);
    if (v.type == SN_UINT) *out = (double)v.u;
    else if (v.type == SN_NEGINT) *out = (double)v.i;
    else if (v.type == SN_FLOAT) *out = v.f;
    else return sn_fail(c, "bad_field", "field '%s' must be a number", name);
    if (!isfinite(*out)) return sn_fail(c, "bad_field", "field '%s' must be finite", name);
    if (*out < lo || *out > hi)
        return sn_fail(c, "bad_field", "field '%s' = %g is outside [%g, %g]", name, *out, lo, hi);
    return NULL;
}

/* A string of at most max_chars characters (code points). */
static const char *sn_string(sn_ctx_t *c, const sn_value_t *m, const char *name, bool required,
                             long max_chars, sn_str_t *out) {
    sn_value_t v;
    if (!sn_find(m, c->end, name, &v)) {
        if (required) return sn_fail(c, "missing_field", "missing field '%s'", name);
        out->ptr = "";
        out->len = 0;
        return NULL;
    }
    if (v.type != SN_STR) return sn_fail(c, "bad_field", "field '%s' must be a string", name);
    if (sn_utf8_chars(v.ptr, v.len) > max_chars)
        return sn_fail(c, "bad_field", "field '%s' is longer than %ld characters", name, max_chars);
    out->ptr = (const char *)v.ptr;
    out->len = v.len;
    return NULL;
}

static bool sn_str_is(sn_str_t s, const char *text) {
    return s.len == strlen(text) && memcmp(s.ptr, text, s.len) == 0;
}

/* NULL if the payload is a valid Direction (then *d is filled), else the rejection reason
 * (a docs/messages.md section 7 key) with a one-line explanation in detail. */
static const char *sn_decode_direction(const uint8_t *buf, size_t len, sn_direction_t *d,
                                       char detail[SN_DETAIL_SIZE]) {
    sn_ctx_t c = {buf + len, detail, ""};
    sn_value_t m, v;
    detail[0] = '\0';
    if (len > SN_DIRECTION_PAYLOAD_LIMIT)
        return sn_fail(&c, "too_large", "payload of %zu bytes exceeds the limit %d", len,
                       SN_DIRECTION_PAYLOAD_LIMIT);
    if (len == 0) return sn_fail(&c, "not_msgpack", "empty payload");
    const char *why = sn_check_msgpack(buf, c.end);
    if (why) return sn_fail(&c, "not_msgpack", "not one msgpack value: %s", why);
    const uint8_t *p = buf;
    sn_read(&p, c.end, &m);
    if (m.type != SN_MAP) return sn_fail(&c, "not_a_map", "payload is not a msgpack map");

    /* header: the version first, so a future format is "bad_version", not "bad_field" */
    if (!sn_find(&m, c.end, "v", &v))
        return sn_fail(&c, "missing_field", "missing field 'v' (format version)");
    if (v.type != SN_UINT || v.u != 1)
        return sn_fail(&c, "bad_version", "version v is not 1, the only one understood");
    SN_TRY(sn_string(&c, &m, "robot", true, 64, &d->robot));
    for (size_t k = 0; k < d->robot.len; k++) {
        char ch = d->robot.ptr[k];
        if (!((ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') || (ch >= '0' && ch <= '9') ||
              ch == '_' || ch == '-'))
            return sn_fail(&c, "bad_field", "bad robot id: use 1 to 64 of A-Z a-z 0-9 _ -");
    }
    if (d->robot.len == 0) return sn_fail(&c, "bad_field", "bad robot id: empty");
    SN_TRY(sn_int(&c, &m, "seq", &d->seq));
    SN_TRY(sn_int(&c, &m, "stamp_ns", &d->stamp_ns));

    /* the decision */
    SN_TRY(sn_number(&c, &m, "angle_deg", -180.0, 180.0, &d->angle_deg));
    SN_TRY(sn_number(&c, &m, "backward", 0.0, 1.0, &d->backward));
    SN_TRY(sn_string(&c, &m, "action", true, 16, &d->action));
    if (!(sn_str_is(d->action, "forward") || sn_str_is(d->action, "left") ||
          sn_str_is(d->action, "right") || sn_str_is(d->action, "backward") ||
          sn_str_is(d->action, "stop")))
        return sn_fail(&c, "bad_field", "unknown action '%.*s'", (int)d->action.len,
                       d->action.ptr);
    sn_value_t inputs;
    if (!sn_find(&m, c.end, "inputs", &inputs))
        return sn_fail(&c, "missing_field", "missing field 'inputs'");
    if (inputs.type != SN_MAP) return sn_fail(&c, "bad_field", "field 'inputs' must be a map");
    c.where = "inputs: ";
    SN_TRY(sn_number(&c, &inputs, "left_pct", 0.0, 100.0, &d->left_pct));
    SN_TRY(sn_number(&c, &inputs, "center_pct", 0.0, 100.0, &d->center_pct));
    SN_TRY(sn_number(&c, &inputs, "right_pct", 0.0, 100.0, &d->right_pct));
    c.where = "";
    SN_TRY(sn_number(&c, &m, "latency_ms", -INFINITY, INFINITY, &d->latency_ms));

    /* optional fields */
    d->stale = false;
    if (sn_find(&m, c.end, "stale", &v)) {
        if (v.type != SN_BOOL) return sn_fail(&c, "bad_field", "field 'stale' must be a boolean");
        d->stale = v.b;
    }
    SN_TRY(sn_string(&c, &m, "reason", false, 1024, &d->reason));
    if (d->stale && !sn_str_is(d->action, "stop"))
        return sn_fail(&c, "bad_field", "stale is true only on 'stop' messages");
    return NULL;
}

#endif /* STEREONAV_DIRECTION_H */
