"""The README's Monitor loop, run as written on a synthetic detector: it reports each change of the
declared code once, not every step of a declaration."""

import contextlib
import io
import re
from pathlib import Path

from fdi.testing.synthetic import synthetic_detector, synthetic_recording

README = Path(__file__).parents[1] / "README.md"


def monitor_loop() -> str:
    """The README's Python block that steps a Monitor, without its export line."""
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)
    (loop,) = [b for b in blocks if "monitor.step(" in b]
    return "\n".join(line for line in loop.splitlines() if "det.export(" not in line)


def test_the_readme_monitor_loop_prints_each_change_of_code_once():
    det = synthetic_detector(dof=3, joints=(0, 2), hidden=6, n_faults=2, n_centers=30, seed=0)
    rec = synthetic_recording(det, [1], 60, onset=20, seed=3)
    stream = list(zip(rec["q"][0], rec["qd"][0], rec["tau"][0]))
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(monitor_loop(), {"det": det, "stream": stream})
    codes = det.detect(rec["q"][0], rec["qd"][0], rec["tau"][0]).alarms.tolist()
    changes, declared = [], 0
    for code in codes:
        if code >= 0 and code != declared:
            declared = code
            changes.append(f"fault: {det.alarm_names[code - 1] if code else 'none'}")
    assert changes and changes[0] == "fault: fault1" and codes.count(1) > 1  # a declaration over several steps
    assert printed.getvalue().splitlines() == changes
