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
 * In short, as docs/messages.md sections 3 and 7 say: the payload's map is walked once,
 * key by key. Every key and the value of every Direction field are read (a string must be
 * UTF-8); the value of any other field, of any type, is passed over by its length without
 * being decoded (arrays and maps element by element: at most 1024 nested containers, no
 * type byte 0xc1). Then the fields are checked in the order of the spec; an array, map or
 * ext where a field's value belongs is "bad_field", a nil field counts as absent, and of
 * duplicate keys the last one counts.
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
#define SN_MAX_DEPTH 1024                /* nested containers in one value passed over */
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
            v->type = SN_EXT; v->len = 1u << (t - 0xd4); q++; /* the ext's type code */
            break;
        case 0xd9: case 0xda: case 0xdb: kind = SN_STR; n = 1 << (t - 0xd9); break;
        case 0xdc: case 0xdd: kind = SN_ARRAY; n = 2 << (t - 0xdc); break;
        case 0xde: case 0xdf: kind = SN_MAP; n = 2 << (t - 0xde); break;
        default: return -2; /* 0xc1 */
    }
    if (kind >= 0) {
        if (end - q < n) return -1;
        v->type = kind; v->len = (uint32_t)sn_be(q, n); q += n;
        if (kind == SN_EXT && end - q < 1) return -1;
        if (kind == SN_EXT) q++; /* the ext's type code: never looked at */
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

/* Pass over the value at *p (its head into *v): a string, bin or ext by its length, an array
 * or map element by element, nothing decoded, as msgpack-python's Unpacker.skip does: at
 * most SN_MAX_DEPTH containers open at once, counted from this value. With utf8, a string
 * value must be UTF-8 (a key, or a Direction field's value: Python decodes those). NULL, or
 * why this is not msgpack. */
static const char *sn_pass(const uint8_t **p, const uint8_t *end, bool utf8, sn_value_t *v) {
    /* items still to pass in each open container (a map counts keys and values); sn_read
     * checked that they fit in the bytes left, so in 32 bits for any payload under 2 GiB */
    uint32_t left[SN_MAX_DEPTH];
    int top = 0;
    sn_value_t item;
    const uint8_t *start = *p;
    do {
        int got = sn_read(p, end, &item);
        if (got < 0) return got == -1 ? "truncated" : "invalid msgpack type byte";
        if (item.type == SN_ARRAY || item.type == SN_MAP) {
            if (top >= SN_MAX_DEPTH) return "nested too deeply";
            if (item.len > 0) {
                left[top++] = item.len * (item.type == SN_MAP ? 2u : 1u);
                continue; /* pass its elements */
            }
        } else if (utf8 && top == 0 && item.type == SN_STR) { /* the value itself a string */
            if (sn_utf8_chars(item.ptr, item.len) < 0) return "a string that is not UTF-8";
        }
        /* one item passed: close every container it completes */
        while (top > 0 && --left[top - 1] == 0) top--;
    } while (top > 0);
    sn_read(&start, end, v); /* the value's own head, read fine above */
    return NULL;
}

/* Field indexes: the Direction's fields, then those of its `inputs` map. */
enum { SN_V, SN_ROBOT, SN_SEQ, SN_STAMP, SN_ANGLE, SN_BACKWARD, SN_ACTION, SN_INPUTS,
       SN_LATENCY, SN_STALE, SN_REASON, SN_LEFT, SN_CENTER, SN_RIGHT, SN_FIELDS };
static const char *const sn_names[SN_FIELDS] = {
    "v", "robot", "seq", "stamp_ns", "angle_deg", "backward", "action", "inputs",
    "latency_ms", "stale", "reason", "left_pct", "center_pct", "right_pct"};

static bool sn_is_map(const uint8_t *p, const uint8_t *end) {
    return p < end && ((*p & 0xf0) == 0x80 || *p == 0xde || *p == 0xdf);
}

/* Walk the n entries of a map from *p: each key is read; the value of a field among
 * sn_names[first..last) too, and where it starts goes to at[] (a later duplicate wins);
 * every other value is passed over unread. `inputs` holding a map is walked the same way
 * (its own fields at[SN_LEFT..]). NULL, or why the payload is not msgpack. */
static const char *sn_walk(const uint8_t **p, const uint8_t *end, uint32_t n, int first,
                           int last, const uint8_t **at) {
    for (uint32_t k = 0; k < n; k++) {
        sn_value_t key, value;
        const char *why = sn_pass(p, end, true, &key);
        if (why) return why;
        int f = first; /* which field the key names, or last */
        while (f < last && !(key.type == SN_STR && key.len == strlen(sn_names[f]) &&
                             memcmp(key.ptr, sn_names[f], key.len) == 0))
            f++;
        if (f < last) at[f] = *p;
        if (f == SN_INPUTS) { /* a new inputs replaces the old one, entries and all */
            at[SN_LEFT] = at[SN_CENTER] = at[SN_RIGHT] = NULL;
            if (sn_is_map(*p, end)) {
                if (sn_read(p, end, &value) < 0) return "truncated";
                why = sn_walk(p, end, value.len, SN_LEFT, SN_FIELDS, at);
                if (why) return why;
                continue;
            }
        }
        why = sn_pass(p, end, f < last, &value);
        if (why) return why;
    }
    return NULL;
}

/* The value of a field found by sn_walk; false if absent or nil. */
static bool sn_get(const uint8_t *at, const uint8_t *end, sn_value_t *v) {
    return at != NULL && sn_read(&at, end, v) == 0 && v->type != SN_NIL;
}

/* ------------------------------------------------------------------ fields */

typedef struct {
    const uint8_t *end;
    const uint8_t *at[SN_FIELDS]; /* where each field's value starts, NULL if absent */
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

/* A required field's value into *v, else "missing_field". */
static const char *sn_required(sn_ctx_t *c, int f, sn_value_t *v) {
    if (sn_get(c->at[f], c->end, v)) return NULL;
    return sn_fail(c, "missing_field", "missing field '%s'", sn_names[f]);
}

/* An integer 0 .. 2^63-1. */
static const char *sn_int(sn_ctx_t *c, int f, uint64_t *out) {
    sn_value_t v;
    SN_TRY(sn_required(c, f, &v));
    if (v.type == SN_NEGINT || (v.type == SN_UINT && v.u > (uint64_t)INT64_MAX))
        return sn_fail(c, "bad_field", "field '%s' is outside 0..2^63-1", sn_names[f]);
    if (v.type != SN_UINT)
        return sn_fail(c, "bad_field", "field '%s' must be an integer", sn_names[f]);
    *out = v.u;
    return NULL;
}

/* A number: integer, float32 or float64, finite, lo <= x <= hi (floats, like Python). */
static const char *sn_number(sn_ctx_t *c, int f, double lo, double hi, double *out) {
    sn_value_t v;
    SN_TRY(sn_required(c, f, &v));
    if (v.type == SN_UINT) *out = (double)v.u;
    else if (v.type == SN_NEGINT) *out = (double)v.i;
    else if (v.type == SN_FLOAT) *out = v.f;
    else return sn_fail(c, "bad_field", "field '%s' must be a number", sn_names[f]);
    if (!isfinite(*out)) return sn_fail(c, "bad_field", "field '%s' must be finite", sn_names[f]);
    if (*out < lo || *out > hi)
        return sn_fail(c, "bad_field", "field '%s' = %g is outside [%g, %g]", sn_names[f], *out,
                       lo, hi);
    return NULL;
}

/* A string of at most max_chars characters (code points); sn_walk checked its UTF-8. */
static const char *sn_string(sn_ctx_t *c, int f, bool required, long max_chars, sn_str_t *out) {
    sn_value_t v;
    out->ptr = "";
    out->len = 0;
    if (!sn_get(c->at[f], c->end, &v)) return required ? sn_required(c, f, &v) : NULL;
    if (v.type != SN_STR)
        return sn_fail(c, "bad_field", "field '%s' must be a string", sn_names[f]);
    if (sn_utf8_chars(v.ptr, v.len) > max_chars)
        return sn_fail(c, "bad_field", "field '%s' is longer than %ld characters", sn_names[f],
                       max_chars);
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
    sn_ctx_t c = {.end = buf + len, .detail = detail, .where = ""};
    sn_value_t m, v;
    detail[0] = '\0';
    if (len > SN_DIRECTION_PAYLOAD_LIMIT)
        return sn_fail(&c, "too_large", "payload of %zu bytes exceeds the limit %d", len,
                       SN_DIRECTION_PAYLOAD_LIMIT);
    if (len == 0) return sn_fail(&c, "not_msgpack", "empty payload");

    /* one walk over the map; anything but a map is only passed over (it is not_a_map if
     * it is one whole msgpack value) */
    const uint8_t *p = buf;
    bool is_map = sn_is_map(p, c.end);
    const char *why;
    if (!is_map) why = sn_pass(&p, c.end, false, &m);
    else if (sn_read(&p, c.end, &m) < 0) why = "truncated";
    else why = sn_walk(&p, c.end, m.len, SN_V, SN_LEFT, c.at);
    if (!why && p != c.end) why = "extra data after the value";
    if (why) return sn_fail(&c, "not_msgpack", "not one msgpack value: %s", why);
    if (!is_map) return sn_fail(&c, "not_a_map", "payload is not a msgpack map");

    /* header: the version first, so a future format is "bad_version", not "bad_field" */
    if (!sn_get(c.at[SN_V], c.end, &v))
        return sn_fail(&c, "missing_field", "missing field 'v' (format version)");
    if (v.type != SN_UINT || v.u != 1)
        return sn_fail(&c, "bad_version", "version v is not 1, the only one understood");
    SN_TRY(sn_string(&c, SN_ROBOT, true, 64, &d->robot));
    for (size_t k = 0; k < d->robot.len; k++) {
        char ch = d->robot.ptr[k];
        if (!((ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') || (ch >= '0' && ch <= '9') ||
              ch == '_' || ch == '-'))
            return sn_fail(&c, "bad_field", "bad robot id: use 1 to 64 of A-Z a-z 0-9 _ -");
    }
    if (d->robot.len == 0) return sn_fail(&c, "bad_field", "bad robot id: empty");
    SN_TRY(sn_int(&c, SN_SEQ, &d->seq));
    SN_TRY(sn_int(&c, SN_STAMP, &d->stamp_ns));

    /* the decision */
    SN_TRY(sn_number(&c, SN_ANGLE, -180.0, 180.0, &d->angle_deg));
    SN_TRY(sn_number(&c, SN_BACKWARD, 0.0, 1.0, &d->backward));
    SN_TRY(sn_string(&c, SN_ACTION, true, 16, &d->action));
    if (!(sn_str_is(d->action, "forward") || sn_str_is(d->action, "left") ||
          sn_str_is(d->action, "right") || sn_str_is(d->action, "backward") ||
          sn_str_is(d->action, "stop")))
        return sn_fail(&c, "bad_field", "unknown action '%.*s'", (int)d->action.len,
                       d->action.ptr);
    SN_TRY(sn_required(&c, SN_INPUTS, &v));
    if (v.type != SN_MAP) return sn_fail(&c, "bad_field", "field 'inputs' must be a map");
    c.where = "inputs: ";
    SN_TRY(sn_number(&c, SN_LEFT, 0.0, 100.0, &d->left_pct));
    SN_TRY(sn_number(&c, SN_CENTER, 0.0, 100.0, &d->center_pct));
    SN_TRY(sn_number(&c, SN_RIGHT, 0.0, 100.0, &d->right_pct));
    c.where = "";
    SN_TRY(sn_number(&c, SN_LATENCY, -INFINITY, INFINITY, &d->latency_ms));

    /* optional fields */
    d->stale = false;
    if (sn_get(c.at[SN_STALE], c.end, &v)) {
        if (v.type != SN_BOOL) return sn_fail(&c, "bad_field", "field 'stale' must be a boolean");
        d->stale = v.b;
    }
    SN_TRY(sn_string(&c, SN_REASON, false, 1024, &d->reason));
    if (d->stale && !sn_str_is(d->action, "stop"))
        return sn_fail(&c, "bad_field", "stale is true only on 'stop' messages");
    return NULL;
}

#endif /* STEREONAV_DIRECTION_H */
