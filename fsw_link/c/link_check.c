/* link_check: the EM's end of a link check over a serial line (a pty in the tests, a USB UART on the bench),
 * written against tsat_link.h only, so it names no record and no signal: it checks whatever the DBC says.
 *
 *     link_check PORT ROUNDS COMMANDS SEED GARBAGE
 *
 * 1. Sends ROUNDS rounds of every telemetry record: round 0 every signal at its DBC minimum, round 1 at its
 *    maximum, the others random in range; after each round GARBAGE random bytes ended by 0x00, one frame with a
 *    wrong CRC (on the first record's id) and one frame of an id the dictionary does not have.
 * 2. Receives until COMMANDS records have arrived (exit 1 after 20 s without a byte).
 * Prints one JSON object a line: {"sent": NAME, "seq": N, "values": {...}} for every record sent (the values
 * as the far side must decode them), {"received": ...} for every record received, and last
 * {"garbage_sent": N, "counters": {...}}: N bytes the far side must count as discarded, and this end's counters.
 */
#define _DEFAULT_SOURCE
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <sys/select.h>
#include <termios.h>
#include <unistd.h>

#include "tsat_link.h"

#define UNKNOWN_ID 0x7F0u
#define IDLE_TIMEOUT_S 20

static uint64_t rng_state;

static uint64_t next_random(void) /* xorshift64* */
{
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return rng_state * 0x2545F4914F6CDD1DULL;
}

static void write_all(void *context, const uint8_t *bytes, size_t size)
{
    int fd = *(int *)context;
    while (size > 0) {
        ssize_t n = write(fd, bytes, size);
        if (n <= 0) {
            perror("link_check: write");
            exit(1);
        }
        bytes += n;
        size -= (size_t)n;
    }
}

static void print_record(const char *direction, size_t message, const void *record, uint8_t seq)
{
    const struct tsat_link_message *m = &tsat_link_messages[message];
    printf("{\"%s\": \"%s\", \"seq\": %u, \"values\": {", direction, m->name, seq);
    for (size_t k = 0; k < m->signal_count; k++) {
        printf("%s\"%s\": %.17g", k ? ", " : "", m->signals[k].name, m->signals[k].get(record));
    }
    printf("}}\n");
}

static void on_record(void *context, size_t message, const void *record, uint8_t seq)
{
    (void)context;
    print_record("received", message, record, seq);
}

/* Bytes the far side cannot use: random noise ended by a delimiter, and a frame whose CRC is wrong. */
static size_t send_garbage(int fd, size_t size)
{
    uint8_t noise[4096], raw[TSAT_LINK_MIN_RAW + 8] = {0}, wire[TSAT_LINK_MAX_WIRE];
    for (int k = 0; k < 4; k++) { /* a known id (the dictionary's first record), 8 zero bytes */
        raw[k] = (uint8_t)(tsat_link_messages[0].id >> (8 * k));
    }
    raw[4] = 8;
    for (size_t done = 0; done < size;) {
        size_t n = size - done < sizeof(noise) ? size - done : sizeof(noise);
        for (size_t k = 0; k < n; k++) {
            noise[k] = (uint8_t)next_random();
        }
        write_all(&fd, noise, n);
        done += n;
    }
    write_all(&fd, (const uint8_t *)"", 1);
    uint16_t bad_crc = (uint16_t)(tsat_link_crc16(raw, 13) ^ 0x0100u);
    raw[13] = (uint8_t)bad_crc;
    raw[14] = (uint8_t)(bad_crc >> 8);
    size_t encoded = tsat_link_cobs_encode(raw, sizeof(raw), wire);
    wire[encoded] = 0;
    write_all(&fd, wire, encoded + 1);
    return size + 1 + encoded + 1;
}

static void send_unknown_id(int fd)
{
    uint8_t data[8] = {0}, wire[TSAT_LINK_MAX_WIRE];
    write_all(&fd, wire, tsat_link_encode_frame(UNKNOWN_ID, false, data, sizeof(data), wire));
}

int main(int argc, char **argv)
{
    if (argc != 6) {
        fprintf(stderr, "usage: link_check PORT ROUNDS COMMANDS SEED GARBAGE\n");
        return 2;
    }
    int fd = open(argv[1], O_RDWR | O_NOCTTY);
    if (fd < 0) {
        perror(argv[1]);
        return 2;
    }
    struct termios tio;
    if (tcgetattr(fd, &tio) == 0) {
        cfmakeraw(&tio);
        tcsetattr(fd, TCSANOW, &tio);
    }
    long rounds = atol(argv[2]), commands = atol(argv[3]);
    size_t garbage = (size_t)atol(argv[5]);
    rng_state = (uint64_t)atoll(argv[4]) * 2654435761ULL + 1u;

    struct tsat_link link;
    tsat_link_init(&link, write_all, on_record, &fd);
    static _Alignas(max_align_t) uint8_t record[4096];
    size_t garbage_sent = 0;
    for (long round = 0; round < rounds; round++) {
        for (size_t i = 0; i < TSAT_LINK_MESSAGE_COUNT; i++) {
            const struct tsat_link_message *m = &tsat_link_messages[i];
            if (!m->telemetry || m->size > sizeof(record)) {
                continue;
            }
            for (size_t k = 0; k < m->signal_count; k++) {
                const struct tsat_link_signal *s = &m->signals[k];
                double u = round == 0 ? 0.0 : round == 1 ? 1.0 : (double)(next_random() >> 11) / 9007199254740992.0;
                s->set(record, s->minimum + u * (s->maximum - s->minimum));
            }
            int seq = tsat_link_send(&link, i, record);
            if (seq < 0) {
                fprintf(stderr, "link_check: %s refused by its pack function\n", m->name);
                return 1;
            }
            print_record("sent", i, record, (uint8_t)seq);
        }
        garbage_sent += send_garbage(fd, garbage);
        send_unknown_id(fd);
    }
    fflush(stdout);

    while (link.counters.records_received < (uint32_t)commands) {
        fd_set readable;
        FD_ZERO(&readable);
        FD_SET(fd, &readable);
        struct timeval timeout = {IDLE_TIMEOUT_S, 0};
        if (select(fd + 1, &readable, NULL, NULL, &timeout) <= 0) {
            fprintf(stderr, "link_check: %u of %ld records after %d s without a byte\n",
                    link.counters.records_received, commands, IDLE_TIMEOUT_S);
            return 1;
        }
        uint8_t buffer[4096];
        ssize_t n = read(fd, buffer, sizeof(buffer));
        if (n <= 0) {
            perror("link_check: read");
            return 1;
        }
        tsat_link_feed(&link, buffer, (size_t)n);
    }
    const struct tsat_link_counters *c = &link.counters;
    const struct tsat_link_framing_counters *f = &link.deframer.counters;
    printf("{\"garbage_sent\": %zu, \"counters\": {\"bytes_discarded\": %u, \"crc_failures\": %u, "
           "\"frames_good\": %u, \"unknown_ids\": %u, \"malformed_lengths\": %u, \"out_of_sequence\": %u, "
           "\"out_of_range\": %u, \"records_skipped\": %u, \"records_received\": %u, \"records_sent\": %u}}\n",
           garbage_sent, f->bytes_discarded, f->crc_failures, c->frames_good, c->unknown_ids,
           f->malformed_lengths + c->malformed_lengths, c->out_of_sequence, c->out_of_range, c->records_skipped,
           c->records_received, c->records_sent);
    return 0;
}
