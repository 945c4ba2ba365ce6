import json
import subprocess
import sys
import zipfile

import pytest
import torch

from fdi.detect.detector import EXPORT_META
from tests.tolerances import ROUNDING

# Runs in a fresh interpreter where importing fdi fails (an installed fdi is blocked in sys.modules),
# so loading the program proves it needs torch alone; on the suite's thread count, so that it runs
# the same ops as the monitor here and must give identical scores.
PLAIN_TORCH = """
import sys
sys.modules["fdi"] = None
import torch
torch.set_num_threads(int(sys.argv[4]))
try:
    import fdi
    sys.exit("fdi is importable: the test would prove nothing")
except ModuleNotFoundError:
    pass
program = torch.jit.load(sys.argv[1])
q, qd, tau = torch.load(sys.argv[2])
codes, scores = [], []
for i in range(q.shape[0]):
    codes.append(program(q[i], qd[i], tau[i]))
    scores.append(program.scores.clone())
torch.save((codes, torch.stack(scores), list(program.faults), program.dt, program.dof), sys.argv[3])
"""


def monitor_outputs(monitor, q, qd, tau):
    monitor.reset()
    codes, scores = [], []
    for i in range(q.shape[0]):
        codes.append(monitor.step(q[i], qd[i], tau[i]))
        scores.append(monitor.scores.clone())
    return codes, torch.stack(scores)


def with_nonfinite(recording, run):
    q, qd, tau = (recording[k][run].clone() for k in ("q", "qd", "tau"))
    q[8, 0], qd[30, 2], tau[41, 2] = float("nan"), float("inf"), float("nan")
    return q, qd, tau


def test_export_runs_with_plain_torch_and_reproduces_step(detector, recording, tmp_path):
    path = detector.export(tmp_path / "monitor.pt")
    q, qd, tau = with_nonfinite(recording, 1)
    torch.save((q, qd, tau), tmp_path / "inputs.pt")
    subprocess.run([sys.executable, "-I", "-c", PLAIN_TORCH, str(path), str(tmp_path / "inputs.pt"),
                    str(tmp_path / "outputs.pt"), str(torch.get_num_threads())],
                   cwd=tmp_path, check=True, capture_output=True, text=True)
    codes, scores, faults, dt, dof = torch.load(tmp_path / "outputs.pt")
    expected_codes, expected_scores = monitor_outputs(detector.monitor(), q, qd, tau)
    assert codes == expected_codes and -1 in codes and 1 in codes
    # the export runs the folded constants as torch ops, the Monitor as numpy products: rounding apart
    torch.testing.assert_close(scores, expected_scores, rtol=0, atol=ROUNDING, equal_nan=True)
    assert (faults, dt, dof) == (detector.faults, detector.dt, detector.dof)


def test_export_state_reset_and_metadata(detector, recording, tmp_path):
    program = torch.jit.load(detector.export(tmp_path / "monitor.pt"))
    monitor = detector.monitor()
    for run in range(4):
        q, qd, tau = with_nonfinite(recording, run)
        program.reset()
        codes, scores = [], []
        for i in range(q.shape[0]):
            codes.append(program(q[i], qd[i], tau[i]))
            scores.append(program.scores.clone())
        expected_codes, expected_scores = monitor_outputs(monitor, q, qd, tau)
        assert codes == expected_codes
        torch.testing.assert_close(torch.stack(scores), expected_scores, rtol=0, atol=ROUNDING, equal_nan=True)
    assert program.joints == detector.joints and program.n_consecutive == detector.n_consecutive
    with zipfile.ZipFile(tmp_path / "monitor.pt") as archive:
        meta = json.loads(archive.read(next(n for n in archive.namelist() if n.endswith(EXPORT_META))))
    assert meta["faults"] == detector.faults and meta["not_assessed"] == -1 and meta["robot"] == "synthetic"
    assert [p.name for p in tmp_path.iterdir()] == ["monitor.pt"]  # written atomically, no temp file


def test_exported_step_refuses_wrong_shapes(detector, tmp_path):
    program = torch.jit.load(detector.export(tmp_path / "monitor.pt"))
    with pytest.raises(Exception, match=r"qd: expected shape \(3,\) \(all joints of synthetic\)"):
        program(torch.zeros(3), torch.zeros(2), torch.zeros(3))
