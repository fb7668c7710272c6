/* The EM's end of the link: records of the link dictionary over the serial framing, as fsw_link/link.py does.
 *
 * Every DBC message is a record: signal `seq` (+1 per record sent, per kind) and, when it needs several frames,
 * the multiplexer `frame`, sent 0..N-1 in order. The table of records (tsat_link_dict.h/.c) and their pack/unpack
 * code (tsat.h/.c, cantools' C generator) are generated from the DBC at build time (python -m fsw_link.c_source);
 * this file is hand-written and names no record and no signal.
 */
#ifndef TSAT_LINK_H
#define TSAT_LINK_H

#include "tsat_link_dict.h"
#include "tsat_link_framing.h"

/* One signal of a record, in physical units (the DBC's scale and offset applied by the generated code). */
struct tsat_link_signal {
    const char *name;
    uint8_t frame;            /* frame index that carries it */
    double minimum, maximum;  /* DBC range */
    double (*get)(const void *record);
    void (*set)(void *record, double value);
};

/* One record kind: a DBC message. `record` below is a pointer to its generated struct (struct tsat_<name>_t). */
struct tsat_link_message {
    const char *name;
    uint32_t id;
    bool extended;
    uint8_t length;
    uint8_t frames;
    bool telemetry;           /* sent by the EM */
    size_t size;              /* sizeof its struct */
    void *received;           /* the struct a received record is assembled in */
    int (*pack)(uint8_t *data, void *record, uint8_t seq, uint8_t frame);
    void (*unpack)(void *record, const uint8_t *data, uint8_t *seq, uint8_t *frame);
    bool (*in_range)(const void *record);
    const struct tsat_link_signal *signals;
    size_t signal_count;
};

extern const struct tsat_link_message tsat_link_messages[TSAT_LINK_MESSAGE_COUNT];

/* The same counters as fsw_link's LinkStats, for what this end can see. */
struct tsat_link_counters {
    uint32_t frames_good;       /* known id, the dictionary's length */
    uint32_t unknown_ids;
    uint32_t malformed_lengths; /* known id, another length */
    uint32_t out_of_sequence;   /* frames that did not continue the record being assembled */
    uint32_t out_of_range;      /* complete records with a raw value outside the DBC range */
    uint32_t records_skipped;   /* seq numbers missing between two received records of one kind */
    uint32_t records_received;
    uint32_t records_sent;
};

/* The firmware's UART write (blocking or queued) and its handler of a complete, in-range record. */
typedef void (*tsat_link_write_fn)(void *context, const uint8_t *bytes, size_t size);
typedef void (*tsat_link_record_fn)(void *context, size_t message, const void *record, uint8_t seq);

struct tsat_link {
    struct tsat_link_deframer deframer; /* deframer.counters: bytes_discarded, crc_failures, malformed frames */
    struct tsat_link_counters counters;
    uint8_t next_seq[TSAT_LINK_MESSAGE_COUNT];
    uint8_t partial_seq[TSAT_LINK_MESSAGE_COUNT];
    uint8_t partial_next[TSAT_LINK_MESSAGE_COUNT]; /* next frame index expected, 0 = none under way */
    uint8_t last_seq[TSAT_LINK_MESSAGE_COUNT];
    bool seen[TSAT_LINK_MESSAGE_COUNT];
    tsat_link_write_fn write;
    tsat_link_record_fn on_record;
    void *context;
};

void tsat_link_init(struct tsat_link *link, tsat_link_write_fn write, tsat_link_record_fn on_record, void *context);

/* Send one record (message index TSAT_LINK_<NAME>, its struct filled in) with the next seq of its kind;
 * returns that seq, or -1 if the generated pack code refused it. */
int tsat_link_send(struct tsat_link *link, size_t message, void *record);

/* Feed received bytes (any split); calls on_record for every complete, consistent, in-range record. */
void tsat_link_feed(struct tsat_link *link, const uint8_t *bytes, size_t size);

/* The index of a record kind by its DBC name, or TSAT_LINK_MESSAGE_COUNT. */
size_t tsat_link_find(const char *name);

#endif
