#!/usr/bin/env python3
"""Column norms of the first layer of a V(o, h) critic (infadp.value_input: obs_and_actor_state),
read from a checkpoint's safetensors file: one norm per input, the observation's first, then the
actor state's. A crude sign of whether the critic reads h (a weight, not a sensitivity: the
inputs' scales differ). Standard library only.
Usage: critic_columns.py OBS_DIM CHECKPOINT.safetensors [...]"""
import json
import math
import struct
import sys


def first_layer(path):
    raw = open(path, "rb").read()
    n = struct.unpack("<Q", raw[:8])[0]
    header = json.loads(raw[8:8 + n])
    meta = header["critic.trunk.0.weight"]
    assert meta["dtype"] == "F32", meta
    s, e = meta["data_offsets"]
    values = struct.unpack("<%df" % ((e - s) // 4), raw[8 + n + s:8 + n + e])
    return meta["shape"], values


def main():
    obs_dim = int(sys.argv[1])
    print("checkpoint,obs_column_norm_mean,state_column_norms")
    for path in sys.argv[2:]:
        (rows, cols), w = first_layer(path)
        norms = [math.sqrt(sum(w[r * cols + c] ** 2 for r in range(rows))) for c in range(cols)]
        obs, hid = norms[:obs_dim], norms[obs_dim:]
        print("%s,%.3f,%s" % (path, sum(obs) / len(obs), " ".join("%.3f" % x for x in hid)))


if __name__ == "__main__":
    main()
