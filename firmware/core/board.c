#include "board.h"

#include <stdbool.h>
#include <string.h>

#include "le.h"
#include "servo.h"
#include "watchdog.h"

static void send(struct board *b, uint8_t type, const uint8_t *body, size_t len)
{
    uint8_t wire[FRAME_MAX_WIRE];
    size_t n = frame_encode(type, b->tx_seq, body, len, wire, sizeof wire);
    if (n > 0 && b->write != NULL && b->write(b->write_ctx, wire, n)) {
        b->tx_seq++;
    }
}

static void send_ack(struct board *b, uint16_t seq, enum ack_status status)
{
    uint8_t body[ACK_BODY_LEN];
    le_put_u16(body, seq);
    body[2] = (uint8_t)status;
    send(b, MSG_ACK, body, sizeof body);
}

static void send_telem(struct board *b)
{
    uint8_t body[TELEM_BODY_LEN];
    le_put_u16(body, b->last_seq);
    for (unsigned ch = 0; ch < PROTOCOL_CHANNELS; ch++) {
        le_put_u16(body + 2 + 2 * ch, b->applied_q[ch]);
    }
    body[10] = (uint8_t)b->state;
    le_put_u16(body + 11, (uint16_t)b->decoder.errors);
    le_put_u16(body + 13, b->clamp_hits);
    le_put_u16(body + 15, b->watchdog_trips);
    send(b, MSG_TELEM, body, sizeof body);
}

static void send_info(struct board *b)
{
    uint8_t body[FRAME_MAX_BODY];
    size_t n = 2;
    body[0] = PROTOCOL_VERSION;
    body[1] = PROTOCOL_CHANNELS;
    for (const char *p = b->firmware; p != NULL && *p != '\0' && n < sizeof body; p++) {
        body[n++] = (uint8_t)*p;
    }
    send(b, MSG_INFO, body, n);
}

static bool armed(const struct board *b)
{
    return b->state != STATE_DISARMED && b->state != STATE_ESTOP;
}

/* A host target clamped into the channel's limits; each pulse clamped counts one clamp_hit. */
static uint16_t clamp_counted(struct board *b, unsigned ch, uint16_t q)
{
    uint16_t clamped = servo_clamp(q, b->config.min_q[ch], b->config.max_q[ch]);
    if (clamped != q) {
        b->clamp_hits++;
    }
    return clamped;
}

void board_init(struct board *b, uint32_t now_ms, const char *firmware, board_write_fn write, void *ctx)
{
    config_default(&b->config);
    for (unsigned ch = 0; ch < PROTOCOL_CHANNELS; ch++) {
        b->target_q[ch] = b->config.home_q[ch];
        b->applied_q[ch] = 0;
    }
    b->state = STATE_DISARMED;
    b->clamp_hits = 0;
    b->watchdog_trips = 0;
    b->tx_seq = 0;
    b->last_seq = 0;
    b->last_valid_ms = now_ms;
    b->next_frame_ms = now_ms + BOARD_FRAME_MS;
    frame_decoder_init(&b->decoder);
    b->firmware = firmware;
    b->write = write;
    b->write_ctx = ctx;
}

static void on_set_targets(struct board *b, const struct frame *f, bool apply)
{
    if (f->body_len != TARGETS_BODY_LEN) {
        send_ack(b, f->seq, ACK_BAD_LENGTH);
        return;
    }
    if (!armed(b)) {
        send_ack(b, f->seq, ACK_NOT_ARMED);
        return;
    }
    /* Every accepted SET_TARGETS counts its clamps on receipt, newest or not: the count must not
     * depend on how the bytes were split into reads (one pty read here, one byte at a time on
     * the chip). */
    uint16_t clamped[PROTOCOL_CHANNELS];
    for (unsigned ch = 0; ch < PROTOCOL_CHANNELS; ch++) {
        clamped[ch] = clamp_counted(b, ch, le_get_u16(f->body + 2 * ch));
    }
    if (!apply) {
        return; /* a newer SET_TARGETS came in the same burst */
    }
    for (unsigned ch = 0; ch < PROTOCOL_CHANNELS; ch++) {
        b->target_q[ch] = clamped[ch];
    }
    b->state = STATE_ACTIVE;
    send_telem(b);
}

static void on_config(struct board *b, const struct frame *f)
{
    enum ack_status status = config_decode(f->body, f->body_len, &b->config);
    if (status == ACK_OK) {
        for (unsigned ch = 0; ch < PROTOCOL_CHANNELS; ch++) {
            const uint16_t lo = b->config.min_q[ch], hi = b->config.max_q[ch];
            if (!armed(b)) {
                b->target_q[ch] = b->config.home_q[ch];
            }
            /* New limits bind at once: nothing may keep or head for a pulse outside them. */
            b->target_q[ch] = servo_clamp(b->target_q[ch], lo, hi);
            b->applied_q[ch] = servo_clamp(b->applied_q[ch], lo, hi);
        }
    }
    send_ack(b, f->seq, status);
}

static void on_arm(struct board *b, const struct frame *f)
{
    if (f->body_len != 2 || le_get_u16(f->body) != ARM_MAGIC) {
        send_ack(b, f->seq, ACK_BAD_VALUE);
        return;
    }
    if (!armed(b)) {
        /* Outputs start at the current targets (inside the limits since the last CONFIG). */
        for (unsigned ch = 0; ch < PROTOCOL_CHANNELS; ch++) {
            b->target_q[ch] = servo_clamp(b->target_q[ch], b->config.min_q[ch], b->config.max_q[ch]);
            b->applied_q[ch] = b->target_q[ch];
        }
    }
    b->state = STATE_ACTIVE;
    send_ack(b, f->seq, ACK_OK);
}

static void on_frame(struct board *b, const struct frame *f, bool apply)
{
    switch (f->type) {
    case MSG_SET_TARGETS:
        on_set_targets(b, f, apply);
        break;
    case MSG_PING:
        send_telem(b);
        break;
    case MSG_CONFIG:
        on_config(b, f);
        break;
    case MSG_ESTOP:
        b->state = STATE_ESTOP;
        for (unsigned ch = 0; ch < PROTOCOL_CHANNELS; ch++) {
            b->applied_q[ch] = 0;
        }
        send_ack(b, f->seq, ACK_OK);
        break;
    case MSG_GET_INFO:
        send_info(b);
        break;
    case MSG_ARM:
        on_arm(b, f);
        break;
    default:
        send_ack(b, f->seq, ACK_BAD_VALUE); /* unknown, or a board -> host type */
        break;
    }
}

void board_receive(struct board *b, const uint8_t *data, size_t len, uint32_t now_ms)
{
    struct frame f;
    size_t count = 0, newest = (size_t)-1;
    /* First pass on a copy of the decoder: which complete frame is the newest valid SET_TARGETS?
     * A wrong-length one is refused on its own and must not hide a valid one before it. Only a
     * delimiter completes a frame: a chunk without one (most of the chip's one-byte reads) needs
     * no first pass, nor the copy of the decoder it takes. */
    if (memchr(data, 0, len) != NULL) {
        struct frame_decoder probe = b->decoder;
        for (size_t i = 0; i < len; i++) {
            if (frame_decoder_push(&probe, data[i], &f)) {
                if (f.type == MSG_SET_TARGETS && f.body_len == TARGETS_BODY_LEN) {
                    newest = count;
                }
                count++;
            }
        }
        count = 0;
    }
    for (size_t i = 0; i < len; i++) {
        if (frame_decoder_push(&b->decoder, data[i], &f)) {
            b->last_valid_ms = now_ms;
            b->last_seq = f.seq;
            on_frame(b, &f, count == newest);
            count++;
        }
    }
}

static void pwm_frame(struct board *b, uint32_t now_ms)
{
    enum board_state before = b->state;
    b->state = watchdog_state(b->state, now_ms - b->last_valid_ms, &b->config);
    if (before == STATE_ACTIVE && b->state != STATE_ACTIVE) {
        b->watchdog_trips++;
    }
    if (before != STATE_RELAXED && b->state == STATE_RELAXED) {
        for (unsigned ch = 0; ch < PROTOCOL_CHANNELS; ch++) {
            if (b->config.failsafe == FAILSAFE_OFF) {
                b->target_q[ch] = 0;
            } else if (b->config.failsafe == FAILSAFE_HOME) {
                b->target_q[ch] = b->config.home_q[ch];
            }
        }
    }
    for (unsigned ch = 0; ch < PROTOCOL_CHANNELS; ch++) {
        uint16_t q = armed(b) ? servo_slew(b->applied_q[ch], b->target_q[ch], b->config.slew_q) : 0;
        /* Defence in depth: whatever led here, the output stays inside the limits. */
        b->applied_q[ch] = servo_clamp(q, b->config.min_q[ch], b->config.max_q[ch]);
    }
    send_telem(b);
}

void board_tick(struct board *b, uint32_t now_ms)
{
    while ((int32_t)(now_ms - b->next_frame_ms) >= 0) {
        pwm_frame(b, now_ms);
        b->next_frame_ms += BOARD_FRAME_MS;
        if ((int32_t)(now_ms - b->next_frame_ms) >= 0) {
            b->next_frame_ms = now_ms + BOARD_FRAME_MS; /* fell behind: skip, never catch up in a burst */
        }
    }
}
