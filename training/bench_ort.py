"""Times onnxruntime on a policy.onnx for the batch sizes `laei bench` asks for; prints JSON.

    python training/bench_ort.py models/laei/policy.onnx --batches 1,5,100 --iterations 5000

One thread (as tract runs on the vehicle), inputs drawn once, every session.run timed with
perf_counter_ns. Also used by the parity test with --check: it prints the actions for given inputs.
"""
import argparse
import json
import sys
import time

import numpy as np
import onnxruntime as ort


def session(path):
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    return ort.InferenceSession(path, sess_options=opts, providers=["CPUExecutionProvider"])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("model")
    ap.add_argument("--batches", default="1,5,100")
    ap.add_argument("--iterations", type=int, default=5000)
    ap.add_argument("--check", help="a JSON file [[50 floats], ...]: print the actions for it")
    a = ap.parse_args()
    s = session(a.model)
    name = s.get_inputs()[0].name
    dim = s.get_inputs()[0].shape[1]
    if a.check:
        x = np.asarray(json.load(open(a.check)), dtype=np.float32)
        print(json.dumps(s.run(None, {name: x})[0].astype(float).tolist()))
        return
    rng = np.random.default_rng(0)
    out = {"onnxruntime": ort.__version__, "batches": {}}
    for b in [int(v) for v in a.batches.split(",")]:
        x = rng.standard_normal((b, dim)).astype(np.float32)
        for _ in range(200):
            s.run(None, {name: x})
        t = np.empty(a.iterations)
        for i in range(a.iterations):
            t0 = time.perf_counter_ns()
            s.run(None, {name: x})
            t[i] = (time.perf_counter_ns() - t0) / 1000.0
        t.sort()
        out["batches"][str(b)] = {
            "p50_us": float(np.percentile(t, 50)),
            "p99_us": float(np.percentile(t, 99)),
        }
    json.dump(out, sys.stdout)
    print()


if __name__ == "__main__":
    main()
