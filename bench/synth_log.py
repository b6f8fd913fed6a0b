"""Write a synthetic daemon log: SECONDS at 1 kHz, every channel, in the daemon's layout.

    python -m bench.synth_log OUT.mcap SECONDS

Per tick: 3 encoder frames received, 3 torque frames sent, a state and a timing
message (8 messages), heartbeats at 10 Hz. JSON is formatted from templates
(far faster than json.dumps), chunks close every second of log time, zstd, as
the daemon writes them.
"""

import json
import math
import sys
import time

from mcap.writer import CompressionType, Writer

from omr_rt.logs.layout import CHANNELS, RUN_METADATA, run_metadata


def main(path: str, seconds: float) -> int:
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=64 << 20, compression=CompressionType.ZSTD)
        w.start(library="omr-rt bench")
        ids = {}
        for topic, schema in CHANNELS.items():
            sid = w.register_schema(schema["title"], "jsonschema", json.dumps(schema).encode())
            ids[topic] = w.register_channel(topic, "json", sid)
        w.add_metadata(RUN_METADATA, run_metadata("bv", "daisy", 0.001, (-0.2, -0.2, -0.35), (0.25, 0.25, 0.3),
                                                  "realtime"))
        rx, tx, st, tm = ids["/can/rx"], ids["/can/tx"], ids["/omr/state"], ids["/omr/timing"]
        t0 = 1.7e9
        n = int(seconds * 1000)
        for k in range(n):
            t = k * 0.001
            ns = int((t0 + t) * 1e9)
            s = math.sin(t)
            for node in range(3):
                frame = (f'{{"timestamp":{t0 + t:.6f},"id":{node * 32 + 9},"is_rtr":false,"is_extended":false,'
                         f'"is_error":false,"dlc":8,"data":[0,0,{k & 255},63,{node},0,0,64]}}').encode()
                w.add_message(rx, ns, frame, ns)
            for node in range(3):
                frame = (f'{{"timestamp":{t0 + t:.6f},"id":{node * 32 + 14},"is_rtr":false,"is_extended":false,'
                         f'"is_error":false,"dlc":4,"data":[0,0,{k & 255},62]}}').encode()
                w.add_message(tx, ns, frame, ns)
            v = f"[{s:.6f},{0.5 * s:.6f},{0.1 * s:.6f}]"
            state = (f'{{"t":{t:.3f},"q":{v},"qdot":{v},"q_d":{v},"qdot_d":{v},"qddot_d":{v},"tau":{v},"tau_ct":{v},'
                     f'"tau_lv":[0.0,0.0,0.0],"f":[0.0,0.0,0.0],"a":[1.0,1.0,1.0]}}').encode()
            w.add_message(st, ns, state, ns)
            w.add_message(tm, ns, f'{{"tick":{k},"wake_latency_us":{5 + k % 7},"compute_us":{70 + k % 13},'
                                  f'"missed":0}}'.encode(), ns)
            if k % 1000 == 999:
                w.flush()  # a chunk per second of log time, as the daemon's logger
        w.finish()
    return 0


if __name__ == "__main__":
    start = time.time()
    main(sys.argv[1], float(sys.argv[2]))
    print(f"wrote {sys.argv[1]} in {time.time() - start:.0f} s", file=sys.stderr)
