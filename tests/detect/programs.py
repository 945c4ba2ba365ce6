"""Running an exported ONNX monitor program (`Detector.export`) with onnxruntime and numpy only, as
a deployment would: shared by the export and monitor tests."""

import json

import numpy as np
import onnxruntime as ort


def session(path):
    """An onnxruntime session on one intra-op thread (as a control loop would run it)."""
    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])


def run_program(program, q, qd, tau):
    """Step an onnxruntime session through one run (T samples, tau with T or T−1 rows) from its reset
    state, with numpy arrays only; returns the codes and the scores of every step."""
    state = np.array(json.loads(program.get_modelmeta().custom_metadata_map["fdi.reset_state"]))
    codes, scores = [], []
    for t in range(len(q)):
        inputs = {"state": state, "q": q[t], "qd": qd[t], "tau": tau[min(t, len(tau) - 1)]}
        state, code, s = program.run(None, inputs)
        codes.append(int(code))
        scores.append(s)
    return codes, np.stack(scores)
