"""The simulation pinned bit for bit: every array of eight reference runs against stored SHA-256s.

The references (tests/data/reference_runs.json) were recorded before the step pipeline was
declared and the package split into subpackages; a refactor must reproduce them exactly. A hash
is a property of one build of the numerical stack, so the check is exact only where the installed
versions are among those recorded beside the hashes (every set of versions that was checked to give
them: MuJoCo 4.1.0 and 4.2.0 give the same bits); elsewhere it is skipped and says why (regenerate
with ``python tests/data/make_reference.py``, which adds the versions when the hashes are unchanged,
after checking a change on purpose).
On a mismatch the message names every array that differs.
"""

from __future__ import annotations

import json
import platform
import sys
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).resolve().parents[1] / "data"
sys.path.insert(0, str(DATA))

from make_reference import array_digest, cases, run_case  # noqa: E402

pytestmark = pytest.mark.compile_group("paper-loop-then-python-hosted", 4)

REFERENCE = json.loads((DATA / "reference_runs.json").read_text())


def _versions() -> dict[str, str]:
    import mujoco
    import numba

    return {"mujoco": mujoco.__version__, "numpy": np.__version__, "numba": numba.__version__,
            "python": platform.python_version(), "machine": platform.machine()}


def _params():
    out = []
    for name, spec in cases().items():
        marks = [pytest.mark.slow] if spec.get("slow") else []
        out.append(pytest.param(name, spec, marks=marks, id=name))
    return out


@pytest.mark.parametrize(("name", "spec"), _params())
def test_run_reproduces_its_reference_bit_for_bit(name, spec):
    here = _versions()
    if here not in REFERENCE["versions"]:
        pytest.skip(f"references recorded with {REFERENCE['versions']}, this is {here}")
    ref = REFERENCE["cases"][name]
    res = run_case(spec)
    assert res.status == ref["status"], res.message
    assert sorted(res.series) == sorted(ref["sha256"]), "the run's arrays differ from the reference's"
    differ = [k for k in sorted(ref["sha256"]) if array_digest(res.series[k]) != ref["sha256"][k]]
    assert not differ, f"{len(differ)} arrays differ from the reference: {differ}"


def test_the_hash_sees_a_one_ulp_change():
    """The check can fail: one ulp in one element of one array changes its digest."""
    a = np.random.default_rng(0).normal(size=(20, 4, 3))
    before = array_digest(a)
    a[3, 1, 2] = np.nextafter(a[3, 1, 2], np.inf)
    assert array_digest(a) != before
