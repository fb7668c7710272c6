/* Serial framing of CAN frames: see tsat_link_framing.h and fsw_link/README.md ("Serial framing"). */
#include "tsat_link_framing.h"

#include <string.h>

uint16_t tsat_link_crc16(const uint8_t *data, size_t size)
{
    uint16_t crc = 0xFFFFu;
    for (size_t i = 0; i < size; i++) {
        crc ^= (uint16_t)((uint16_t)data[i] << 8);
        for (int bit = 0; bit < 8; bit++) {
            crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
        }
    }
    return crc;
}

size_t tsat_link_cobs_encode(const uint8_t *data, size_t size, uint8_t *out)
{
    size_t code_at = 0, written = 1;
    uint8_t code = 1;
    for (size_t i = 0; i < size; i++) {
        if (data[i] != 0) {
            out[written++] = data[i];
            code++;
        }
        if (data[i] == 0 || code == 0xFFu) {
            out[code_at] = code;
            code = 1;
            code_at = written++;
        }
    }
    out[code_at] = code;
    return written;
}

/* Standard COBS decoding; returns the decoded size, or -1 when a code byte points past the end. */
static int cobs_decode(const uint8_t *data, size_t size, uint8_t *out)
{
    size_t read = 0, written = 0;
    while (read < size) {
        uint8_t code = data[read++];
        if (code == 0 || read + code - 1u > size) {
            return -1;
        }
        for (uint8_t k = 1; k < code; k++) {
            out[written++] = data[read++];
        }
        if (code != 0xFFu && read < size) {
            out[written++] = 0;
        }
    }
    return (int)written;
}

size_t tsat_link_encode_frame(uint32_t id, bool extended, const uint8_t *data, size_t length, uint8_t *out)
{
    uint8_t raw[TSAT_LINK_MAX_RAW];
    if (length > TSAT_LINK_MAX_DATA) {
        return 0;
    }
    uint32_t wire_id = id | (extended ? TSAT_LINK_EXTENDED_FLAG : 0u);
    for (int k = 0; k < 4; k++) {
        raw[k] = (uint8_t)(wire_id >> (8 * k));
    }
    raw[4] = (uint8_t)length;
    memcpy(&raw[5], data, length);
    uint16_t crc = tsat_link_crc16(raw, 5u + length);
    raw[5u + length] = (uint8_t)crc;
    raw[6u + length] = (uint8_t)(crc >> 8);
    size_t encoded = tsat_link_cobs_encode(raw, length + TSAT_LINK_MIN_RAW, out);
    out[encoded] = 0;
    return encoded + 1u;
}

void tsat_link_deframer_init(struct tsat_link_deframer *deframer)
{
    memset(deframer, 0, sizeof(*deframer));
}

/* The chunk before a delimiter, checked like fsw_link/framing.py's Deframer._frame. */
static bool check_chunk(struct tsat_link_deframer *d, struct tsat_link_frame *frame)
{
    uint8_t raw[TSAT_LINK_MAX_ENCODED];
    int size = (d->used > TSAT_LINK_MIN_RAW) ? cobs_decode(d->buffer, d->used, raw) : -1;
    if (size < (int)TSAT_LINK_MIN_RAW) {
        return false;
    }
    uint16_t crc = (uint16_t)(raw[size - 2] | (raw[size - 1] << 8));
    if (tsat_link_crc16(raw, (size_t)size - 2u) != crc) {
        d->counters.crc_failures++;
        return false;
    }
    uint32_t wire_id = (uint32_t)raw[0] | ((uint32_t)raw[1] << 8) | ((uint32_t)raw[2] << 16) | ((uint32_t)raw[3] << 24);
    if (raw[4] != size - (int)TSAT_LINK_MIN_RAW) {
        d->counters.malformed_lengths++;
        return false;
    }
    frame->id = wire_id & ~TSAT_LINK_EXTENDED_FLAG;
    frame->extended = (wire_id & TSAT_LINK_EXTENDED_FLAG) != 0;
    frame->length = raw[4];
    memcpy(frame->data, &raw[5], raw[4]);
    return true;
}

bool tsat_link_deframer_push(struct tsat_link_deframer *d, uint8_t byte, struct tsat_link_frame *frame)
{
    if (byte != 0) {
        if (d->overflowed) {
            d->counters.bytes_discarded++;
        } else if (d->used == TSAT_LINK_MAX_ENCODED) { /* no frame is this long: drop it all up to the next 0x00 */
            d->counters.bytes_discarded += (uint32_t)d->used + 1u;
            d->used = 0;
            d->overflowed = true;
        } else {
            d->buffer[d->used++] = byte;
        }
        return false;
    }
    bool good = !d->overflowed && check_chunk(d, frame);
    if (!good) {
        d->counters.bytes_discarded += (uint32_t)d->used + 1u;
    }
    d->used = 0;
    d->overflowed = false;
    return good;
}
