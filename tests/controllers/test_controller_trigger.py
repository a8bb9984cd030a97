"""Event triggers of controllers/README.md §9 at hand-chosen errors, through the stage both loops run."""

import numpy as np

from quavmj.controllers.records import TriggerRecord
from quavmj.controllers.signals import C_E1, C_EP, C_HP, C_NP, C_TP, C_WP, N_SIGNALS
from quavmj.controllers.trigger import MODE_AETM, MODE_FIXED, MODE_TIME, trigger_stage


def _run(mode, omega, u, e1, first=False):
    n = omega.shape[0]
    counts = np.zeros(n, dtype=np.int64)
    f = lambda v: np.full(n, v)  # noqa: E731
    T = TriggerRecord.of(mode, f(0.03), f(0.001), f(0.1), f(1.0), f(0.03))
    sig = np.zeros((n, N_SIGNALS))
    sig[:, C_E1:C_E1 + 3], sig[:, C_WP:C_WP + 3] = e1, omega
    trigger_stage(first, T, sig, C_E1, C_WP, u, counts, C_TP, C_EP, C_HP, C_NP)
    return sig[:, C_TP], sig[:, C_EP], sig[:, C_HP], counts, sig[:, C_NP]


def test_aetm_threshold_and_update():
    u = np.zeros((3, 3))
    omega = np.array([[0.036, 0, 0], [0.02, 0.0, 0.0], [0.0, 0.05, 0.0]])
    e1 = np.array([[0.0, 0, 0], [0, 0, 0], [0.3, 0.4, 0.0]])  # ‖e₁‖ = 0, 0, 0.5
    fired, err, thr, counts, logged = _run(MODE_AETM, omega, u, e1)
    np.testing.assert_allclose(thr, [0.04, 0.04, 0.03 + 0.001 / 0.6])
    np.testing.assert_allclose(err, [0.036, 0.02, 0.05])
    np.testing.assert_array_equal(fired, [0, 0, 1])
    np.testing.assert_array_equal(counts, [0, 0, 1])
    np.testing.assert_array_equal(logged, counts)
    np.testing.assert_allclose(u[2], omega[2])
    np.testing.assert_allclose(u[:2], 0.0)


def test_fixed_time_and_first_step():
    omega = np.array([[0.036, 0, 0], [0.02, 0, 0]])
    fired, _, thr, _, _ = _run(MODE_FIXED, omega, np.zeros((2, 3)), np.zeros((2, 3)))
    np.testing.assert_array_equal(fired, [1, 0])
    np.testing.assert_array_equal(thr, [0.03, 0.03])
    *_, counts, _ = _run(MODE_TIME, np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)))
    np.testing.assert_array_equal(counts, [1, 1])
    *_, counts, _ = _run(MODE_AETM, np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)), first=True)
    np.testing.assert_array_equal(counts, [1, 1])
    *_, counts, _ = _run(MODE_AETM, np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)))
    np.testing.assert_array_equal(counts, [0, 0])  # no drift, not the first step: silent


def test_a_command_exactly_at_the_threshold_is_sent_in_every_mode():
    """(45)/(66) fire on ‖ω − u‖ ≥ threshold: at equality it is sent, one ulp below it is not.
    ω − u = (3, 4, 0) has the exact norm 5."""
    from quavmj.controllers.trigger import MODE_AETM, MODE_FIXED, MODE_TIME, trigger_decide

    above = np.nextafter(5.0, np.inf)
    # fixed threshold 5 and 5 + ulp
    assert trigger_decide(3.0, 4.0, 0.0, 1.0, MODE_FIXED, 0.0, 0.0, 1.0, 0.0, 5.0, False) == (True, 5.0, 5.0)
    assert trigger_decide(3.0, 4.0, 0.0, 1.0, MODE_FIXED, 0.0, 0.0, 1.0, 0.0, above, False)[0] == False  # noqa: E712 (np.bool_ without the JIT)
    # AETM: χ + σ₁/(α‖e₁‖ + σ₂) = 4 + 1/(0·1 + 1) = 5 exactly; with χ one ulp larger it is above 5
    assert trigger_decide(3.0, 4.0, 0.0, 1.0, MODE_AETM, 4.0, 1.0, 1.0, 0.0, 0.0, False) == (True, 5.0, 5.0)
    fire, err, thr = trigger_decide(3.0, 4.0, 0.0, 1.0, MODE_AETM, np.nextafter(4.0, np.inf), 1.0, 1.0, 0.0, 0.0, False)
    assert not fire and thr > err == 5.0
    # time-driven sends a zero error; the first step sends whatever the threshold
    assert trigger_decide(0.0, 0.0, 0.0, 1.0, MODE_TIME, 0.0, 0.0, 1.0, 0.0, 0.0, False)[0] == True  # noqa: E712
    assert trigger_decide(0.0, 0.0, 0.0, 1.0, MODE_FIXED, 0.0, 0.0, 1.0, 0.0, 1e9, True)[0] == True  # noqa: E712
