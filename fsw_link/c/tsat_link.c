/* The EM's end of the link: see tsat_link.h. Record assembly follows fsw_link/dictionary.py's RecordAssembler. */
#include "tsat_link.h"

#include <string.h>

void tsat_link_init(struct tsat_link *link, tsat_link_write_fn write, tsat_link_record_fn on_record, void *context)
{
    memset(link, 0, sizeof(*link));
    tsat_link_deframer_init(&link->deframer);
    link->write = write;
    link->on_record = on_record;
    link->context = context;
}

int tsat_link_send(struct tsat_link *link, size_t message, void *record)
{
    const struct tsat_link_message *m = &tsat_link_messages[message];
    uint8_t seq = link->next_seq[message];
    for (uint8_t frame = 0; frame < m->frames; frame++) {
        uint8_t data[TSAT_LINK_MAX_DATA], wire[TSAT_LINK_MAX_WIRE];
        if (m->pack(data, record, seq, frame) < 0) {
            return -1;
        }
        link->write(link->context, wire, tsat_link_encode_frame(m->id, m->extended, data, m->length, wire));
    }
    link->next_seq[message] = (uint8_t)(seq + 1u);
    link->counters.records_sent++;
    return seq;
}

size_t tsat_link_find(const char *name)
{
    size_t i = 0;
    while (i < TSAT_LINK_MESSAGE_COUNT && strcmp(tsat_link_messages[i].name, name) != 0) {
        i++;
    }
    return i;
}

static void abandon(struct tsat_link *link, size_t i)
{
    link->counters.out_of_sequence++;
    link->partial_next[i] = 0;
}

static void push_frame(struct tsat_link *link, const struct tsat_link_frame *frame)
{
    struct tsat_link_counters *c = &link->counters;
    size_t i = 0;
    while (i < TSAT_LINK_MESSAGE_COUNT
           && (tsat_link_messages[i].id != frame->id || tsat_link_messages[i].extended != frame->extended)) {
        i++;
    }
    if (i == TSAT_LINK_MESSAGE_COUNT) {
        c->unknown_ids++;
        return;
    }
    const struct tsat_link_message *m = &tsat_link_messages[i];
    if (frame->length != m->length) {
        c->malformed_lengths++;
        return;
    }
    c->frames_good++;
    uint8_t seq, index;
    m->unpack(m->received, frame->data, &seq, &index);
    if (index >= m->frames) { /* a frame index the record does not have */
        abandon(link, i);
        return;
    }
    if (index == 0) {
        if (link->partial_next[i] != 0) { /* the previous record never got its last frame */
            c->out_of_sequence++;
        }
        link->partial_seq[i] = seq;
    } else if (link->partial_next[i] != index || link->partial_seq[i] != seq) {
        abandon(link, i);
        return;
    }
    link->partial_next[i] = (uint8_t)(index + 1u);
    if (link->partial_next[i] < m->frames) {
        return;
    }
    link->partial_next[i] = 0;
    if (!m->in_range(m->received)) {
        c->out_of_range++;
        return;
    }
    if (link->seen[i]) {
        c->records_skipped += (uint8_t)(seq - link->last_seq[i] - 1u);
    }
    link->seen[i] = true;
    link->last_seq[i] = seq;
    c->records_received++;
    link->on_record(link->context, i, m->received, seq);
}

void tsat_link_feed(struct tsat_link *link, const uint8_t *bytes, size_t size)
{
    struct tsat_link_frame frame;
    for (size_t k = 0; k < size; k++) {
        if (tsat_link_deframer_push(&link->deframer, bytes[k], &frame)) {
            push_frame(link, &frame);
        }
    }
}
