"""The paper's settings and the project's action and time ranges: one module, imported everywhere.

Robot geometry, inertias and limits are not here: they live in the MJCF
(``assets/hfm.xml``) and :class:`hfm_env.model.HFMParams`. This module holds the numbers
of the planning problem (paper Eq. 8-20), the re-planning loop (Fig. 2, 6) and the
HFM-v0 action, so that the env, the planners and the benchmarks cannot disagree.

Units: s, rad/s^2, rad/s^3, m/s.
"""

from __future__ import annotations

#: time scale factor making the time term comparable to the power term, Eq. (8) (paper: alpha = 10)
ALPHA = 10.0
#: default time/power weight of Eq. (8) (the paper's default; its Table 5 calls it mu)
BETA = 0.5
#: Ts of Eq. (19): the arm stands still at least this long before the predicted contact (s)
T_S = 0.1
#: a_s of Eq. (20): bound on |qdd(tf)| when reaching the contact configuration (rad/s^2).
#: 5.6 rad/s^2 (321 deg/s^2, 37 % of qdd_max) is the smallest value with which the
#: Table 5 case reaches the paper's minimum motion time of 1.33 s (see ``hfm table5``).
A_S = 5.6
#: default motion-time bound t_max = tc - Ts, the one of the paper's Table 5 (s)
T_MAX = 2.0
#: lower bound of tf in the NLP (s)
TF_MIN = 0.05
#: re-planning period T of the env and of the reference policy (s)
PERIOD = 0.02
#: re-planned motions end this long (s) before the latest allowed time tc - Ts: the tracker's tc
#: errs by up to about 0.05 s in the last half second, and arriving exactly at the deadline
#: leaves no room for the tracking error
TIME_MARGIN = 0.1

#: physical ranges of HFM-v0's action (the paper's C): |c2| <= C2_MAX (rad/s^2) ...
C2_MAX = 7.5  # = qdd_max / 2: |qdd(0)| <= qdd_max
#: ... |c3| <= C3_MAX (rad/s^3): covers every verified re-plan of the reference policy (largest seen: 70)
C3_MAX = 100.0
#: ... and tf in TF_RANGE (s)
TF_RANGE = (0.1, 3.0)
#: the spline family's action: each free control point in [q_min - margin, q_max + margin] (rad)
SPLINE_CONTROL_MARGIN = 0.5
#: the button counts as at rest at contact below this tip speed (m/s)
REST_SPEED = 0.05


def replan_t_max(time_to_contact: float, t_s: float = T_S) -> float:
    """The motion-time bound of a re-plan: ``tc - t - Ts - TIME_MARGIN``, clipped to ``TF_RANGE`` (s).

    Parameters
    ----------
    time_to_contact : float
        Predicted time to contact tc - t (s).
    t_s : float
        Safety time Ts (s).

    Examples
    --------
    >>> replan_t_max(1.0)
    0.8
    >>> replan_t_max(0.05), replan_t_max(9.0)
    (0.1, 3.0)
    """
    t = float(time_to_contact) - float(t_s) - TIME_MARGIN
    return min(max(t, TF_RANGE[0]), TF_RANGE[1])
