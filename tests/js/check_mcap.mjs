// Read a session MCAP with Foxglove's own TypeScript implementation and print what it found as one JSON object.
// Indexed reader: summary, statistics, chunk indexes, every message via the indexes with chunk CRCs checked.
// Stream reader: every record in file order with chunk and data-section CRCs checked, to the footer.
// Exit 1 (message on stderr) on anything the readers reject.
import { open, readFile } from "node:fs/promises";
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { FileHandleReadable } from "@mcap/nodejs";
import { loadDecompressHandlers } from "@mcap/support";

const path = process.argv[2];
const decompressHandlers = await loadDecompressHandlers();

async function indexed() {
  const handle = await open(path, "r");
  try {
    const reader = await McapIndexedReader.Initialize({ readable: new FileHandleReadable(handle), decompressHandlers });
    const countsByTopic = {};
    for await (const msg of reader.readMessages({ validateCrcs: true })) {
      const topic = reader.channelsById.get(msg.channelId).topic;
      countsByTopic[topic] = (countsByTopic[topic] ?? 0) + 1;
    }
    const channels = [...reader.channelsById.values()].map((ch) => {
      const schema = reader.schemasById.get(ch.schemaId);
      return {
        id: ch.id, topic: ch.topic, messageEncoding: ch.messageEncoding,
        schemaName: schema?.name ?? null, schemaEncoding: schema?.encoding ?? null,
        schemaJson: schema ? JSON.parse(new TextDecoder().decode(schema.data)) : null,
      };
    });
    const metadata = {};
    for await (const md of reader.readMetadata()) metadata[md.name] = Object.fromEntries(md.metadata);
    const stats = reader.statistics;
    return {
      messageCount: Number(stats.messageCount),
      channelMessageCounts: Object.fromEntries([...stats.channelMessageCounts].map(([k, v]) => [k, Number(v)])),
      chunkCount: reader.chunkIndexes.length, channels, countsByTopic, metadata,
      footerSummaryCrc: reader.footer.summaryCrc,
    };
  } finally {
    await handle.close();
  }
}

function stream(bytes) {
  const reader = new McapStreamReader({ decompressHandlers, validateCrcs: true });
  reader.append(bytes);
  let messages = 0, dataSectionCrc = 0;
  for (let rec; (rec = reader.nextRecord()); ) {
    if (rec.type === "Message") messages++;
    if (rec.type === "DataEnd") dataSectionCrc = rec.dataSectionCrc;
  }
  return { messages, done: reader.done(), dataSectionCrc };
}

try {
  const result = { indexed: await indexed(), stream: stream(await readFile(path)) };
  process.stdout.write(JSON.stringify(result) + "\n");
} catch (err) {
  process.stderr.write(`check_mcap: ${path}: ${err?.stack ?? err}\n`);
  process.exit(1);
}
