/* Serial framing of CAN frames, byte for byte as fsw_link/framing.py frames them:
 *
 *     COBS([CAN id u32 LE][len u8][data][CRC-16/CCITT-FALSE of the preceding bytes, u16 LE]) + 0x00
 *
 * Bit 31 of the id marks a 29-bit id (SocketCAN's CAN_EFF_FLAG). COBS leaves 0x00 only as the delimiter, so
 * the receiver is back in step at the first delimiter after any noise. No heap, no stdio: a firmware links
 * this file as it is.
 */
#ifndef TSAT_LINK_FRAMING_H
#define TSAT_LINK_FRAMING_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#define TSAT_LINK_EXTENDED_FLAG 0x80000000u
#define TSAT_LINK_MAX_DATA 64u                                      /* CAN FD */
#define TSAT_LINK_MIN_RAW 7u                                        /* id 4 + len 1 + CRC 2 */
#define TSAT_LINK_MAX_RAW (TSAT_LINK_MIN_RAW + TSAT_LINK_MAX_DATA)
#define TSAT_LINK_MAX_ENCODED (TSAT_LINK_MAX_RAW + TSAT_LINK_MAX_RAW / 254u + 1u) /* COBS body, no delimiter */
#define TSAT_LINK_MAX_WIRE (TSAT_LINK_MAX_ENCODED + 1u)             /* with the delimiter */

struct tsat_link_frame {
    uint32_t id;      /* without the extended flag */
    bool extended;
    uint8_t length;
    uint8_t data[TSAT_LINK_MAX_DATA];
};

/* Every received byte that is not part of a good frame lands in bytes_discarded; the other two say why. */
struct tsat_link_framing_counters {
    uint32_t bytes_discarded;
    uint32_t crc_failures;      /* COBS decoded, CRC wrong */
    uint32_t malformed_lengths; /* CRC right, length byte disagrees with the payload */
};

struct tsat_link_deframer {
    uint8_t buffer[TSAT_LINK_MAX_ENCODED];
    size_t used;
    bool overflowed; /* more than TSAT_LINK_MAX_ENCODED bytes since the last delimiter: dropping to the next one */
    struct tsat_link_framing_counters counters;
};

/* CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, no final xor ("123456789" -> 0x29B1). */
uint16_t tsat_link_crc16(const uint8_t *data, size_t size);

/* COBS-encode `size` bytes (at most TSAT_LINK_MAX_RAW) into `out`; returns the encoded size (no delimiter). */
size_t tsat_link_cobs_encode(const uint8_t *data, size_t size, uint8_t *out);

/* One CAN frame as it goes on the wire, delimiter included, into `out` (TSAT_LINK_MAX_WIRE bytes);
 * returns its size, or 0 when `length` exceeds TSAT_LINK_MAX_DATA. */
size_t tsat_link_encode_frame(uint32_t id, bool extended, const uint8_t *data, size_t length, uint8_t *out);

void tsat_link_deframer_init(struct tsat_link_deframer *deframer);

/* Feed one received byte; returns true when it completed a good frame, written to `frame`. */
bool tsat_link_deframer_push(struct tsat_link_deframer *deframer, uint8_t byte, struct tsat_link_frame *frame);

#endif
