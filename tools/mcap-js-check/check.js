// Reads a tracker recording with @mcap/core (the MCAP library of Foxglove and Lichtblick): indexed
// reading in time order, metadata, attachments, and the streaming reader with CRC checks on every record.
//   npm install && node check.js ../../pass.mcap
const { McapIndexedReader, McapStreamReader } = require("@mcap/core");
const fzstd = require("fzstd");
const fs = require("fs");
const path = process.argv[2];
const buf = fs.readFileSync(path);
const readable = { size: async () => BigInt(buf.length), read: async (o, l) => buf.subarray(Number(o), Number(o + l)) };
(async () => {
  const decompressHandlers = { zstd: (data, size) => fzstd.decompress(data, new Uint8Array(Number(size))) };
  const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
  const counts = {};
  let last = 0n, n = 0, bad = 0;
  for await (const m of reader.readMessages()) {
    const topic = reader.channelsById.get(m.channelId).topic;
    counts[topic] = (counts[topic] || 0) + 1;
    if (m.logTime < last) bad++;
    last = m.logTime; n++;
    JSON.parse(new TextDecoder().decode(m.data));
  }
  console.log("indexed:", n, "messages, out of order:", bad, JSON.stringify(counts));
  const md = []; for await (const m of reader.readMetadata()) md.push(m.name); console.log("metadata:", md.join(","), "attachments:", reader.attachmentIndexes.length);
  // the streaming reader checks CRCs and record framing from the first byte
  const stream = new McapStreamReader({ decompressHandlers, validateCrcs: true });
  stream.append(buf);
  let records = 0, r;
  while ((r = stream.nextRecord())) records++;
  console.log("stream records:", records, "done:", stream.done());
})().catch(e => { console.error("FAILED", e); process.exit(1); });
