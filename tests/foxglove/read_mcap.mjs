// node read_mcap.mjs FILE.mcap: every message of an MCAP file, decoded as Foxglove decodes it
// (@mcap/core's indexed reader, @foxglove/rosmsg's ros2msg parser, @foxglove/rosmsg2-serialization's
// CDR reader; JSON channels with JSON.parse), one JSON line each: [topic, log time (ns, a string), value].
import { McapIndexedReader } from "@mcap/core";
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import zstd from "@foxglove/wasm-zstd";
import { open } from "node:fs/promises";

const file = await open(process.argv[2], "r");
const size = (await file.stat()).size;
const readable = {
  size: async () => BigInt(size),
  read: async (offset, length) => {
    const buf = new Uint8Array(Number(length));
    await file.read(buf, 0, Number(length), Number(offset));
    return buf;
  },
};
await zstd.isLoaded;
const reader = await McapIndexedReader.Initialize({
  readable,
  decompressHandlers: { zstd: (data, size) => zstd.decompress(data, Number(size)) },
});
const text = new TextDecoder();
const decoders = new Map();
for (const [id, channel] of reader.channelsById) {
  const schema = reader.schemasById.get(channel.schemaId);
  if (channel.messageEncoding === "cdr") {
    const cdr = new MessageReader(parse(text.decode(schema.data), { ros2: true }));
    decoders.set(id, (data) => cdr.readMessage(data));
  } else {
    decoders.set(id, (data) => JSON.parse(text.decode(data)));
  }
}
const plain = (key, value) =>
  ArrayBuffer.isView(value) ? Array.from(value) : typeof value === "bigint" ? Number(value) : value;
const out = [];
for await (const msg of reader.readMessages({ validateCrcs: true })) {
  const topic = reader.channelsById.get(msg.channelId).topic;
  out.push(JSON.stringify([topic, msg.logTime.toString(), decoders.get(msg.channelId)(msg.data)], plain));
}
process.stdout.write(out.join("\n") + "\n");
