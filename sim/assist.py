"""Shared control (paper section 2): the chair watches its user and takes over when the user's
behaviour turns abnormal.

The user follows Figure 2's normal teacher, turns abnormal from step ``onset`` to ``end`` (as in
Figure 6) and normal again. At every step the two-state detector (:class:`learning.anomaly.
BehaviourFilter`, reset points every ``episode_length`` steps as in the protocol) takes in the
chair's observation and the user's action, whoever then drives: the user's joystick is read
all the time. When Pr(abnormal) rises above 1/2 the chair takes over *at that step* (the user's
action is intercepted before it is executed) and drives with the normal model (``takeover=
"drive"``) or stands still (``"stop"``) until Pr(normal) is back above ``hand_back`` (0.9).
``takeover="none"`` is the unassisted user on the same stream.

Each step draws three uniforms, the user's action, the chair's action and the actuator's, whoever
drives; so the assisted and the unassisted runs of one seed share their draws up to the first
takeover, and their differences are the assistance's.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from learning.anomaly import ABNORMAL, NORMAL, BehaviourFilter, alarms
from learning.policy import PolicyModel
from sim.core import Action
from sim.teachers import OBSTACLE_ABNORMAL, OBSTACLE_NORMAL, draw

TAKEOVERS = ("drive", "stop", "none")
ONSET, END, LENGTH = 75, 125, 200
NEAR = 1


@dataclass
class AssistRun:
    """Per step: the belief after the step, the user's action, the executed action (-1: the
    chair stood still), whether the chair drove, and whether the executed action was a bump (a
    forward into a blocked cell) or an approach (a forward at ``near``); the states (one more)."""

    belief: np.ndarray
    user_actions: np.ndarray
    executed: np.ndarray
    chair_drives: np.ndarray
    bumps: np.ndarray
    approaches: np.ndarray
    states: np.ndarray
    onset: int
    end: int

    def takeovers(self) -> list[int]:
        """Steps at which the chair took over."""
        c = self.chair_drives
        return [i for i in range(len(c)) if c[i] and (i == 0 or not c[i - 1])]

    def summary(self) -> dict:
        c = self.chair_drives
        starts = self.takeovers()
        after = [i for i in range(self.onset, len(c)) if c[i]]
        back = [i for i in range(self.end, len(c)) if not c[i]]
        abnormal = slice(self.onset, self.end)
        false = [i for i in starts if i < self.onset or i >= self.end]
        return {
            "takeover_delay": after[0] - self.onset if after else None,
            "abnormal_steps_by_user": int(np.sum(~c[abnormal])),
            "bumps_abnormal": int(np.sum(self.bumps[abnormal])),
            "approaches_abnormal": int(np.sum(self.approaches[abnormal])),
            "false_takeovers": len(false),
            "false_takeovers_first_10_steps": sum(1 for i in false if i < 10),
            "false_takeover_steps": int(np.sum(c[: self.onset]) + np.sum(c[self.end:])),
            # the detector's own alarms (Pr(abnormal) crossing 1/2) in the normal stretches, whoever drives
            "false_alarms": sum(1 for i in alarms(self.belief) if i < self.onset or i >= self.end),
            "hand_back_steps": back[0] - self.end if back else None,
        }


def assist_run(chair, normal: PolicyModel, abnormal: PolicyModel, rng: np.random.Generator,
               takeover: str = "drive", rho: float = 0.02, onset: int = ONSET, end: int = END,
               length: int = LENGTH, episode_length: int = 3, hand_back: float = 0.9,
               greedy: bool = False, prior=(0.5, 0.5)) -> AssistRun:
    """One shared-control run from a uniformly random free state (the grid's draw). ``prior`` is
    the detector's belief before the first step (Figure 6's is 1/2, 1/2)."""
    if takeover not in TAKEOVERS:
        raise ValueError(f"takeover must be one of {', '.join(TAKEOVERS)}, got {takeover!r}")
    world = chair.world
    detector = BehaviourFilter(normal, abnormal, rho=rho, prior=prior)
    pilot = copy.deepcopy(normal)  # the chair's own copy of the normal model, following what is executed
    s = int(rng.integers(world.n_states))
    chair.place(s)
    detector.reset()
    beliefs, users, executed, drives, bumps, approaches, states = [], [], [], [], [], [], [s]
    chair_mode = False
    for t in range(length):
        o = chair.observe("obstacle")
        if t % episode_length == 0:
            detector.reset_models()
            pilot.reset()
        u_user, u_chair, u_act = rng.random(3)
        table = OBSTACLE_ABNORMAL if onset <= t < end else OBSTACLE_NORMAL
        a_user = draw(table[o], u_user)
        belief = detector.step(o, a_user)
        if takeover != "none":
            if not chair_mode and belief[ABNORMAL] > 0.5:
                chair_mode = True
            elif chair_mode and belief[NORMAL] > hand_back:
                chair_mode = False
        if not chair_mode:
            a = a_user
        elif takeover == "drive":
            p = pilot.predict(o)
            a = int(np.argmax(p)) if greedy else draw(p, u_chair)
        else:
            a = -1
        if a >= 0:
            bumps.append(bool(a == Action.FORWARD and world.blocked[s]))
            approaches.append(bool(a == Action.FORWARD and o == NEAR))
            chair.act(a, bool(u_act < world.success_prob))
            pilot.update(o, a)
            s = chair.state()
        else:
            bumps.append(False)
            approaches.append(False)
        beliefs.append(belief)
        users.append(a_user)
        executed.append(a)
        drives.append(chair_mode)
        states.append(s)
    return AssistRun(np.array(beliefs).reshape(-1, 2), np.array(users, np.int64), np.array(executed, np.int64),
                     np.array(drives, bool), np.array(bumps, bool), np.array(approaches, bool),
                     np.array(states, np.int64), onset, end)


def assist_trials(chair, normal: PolicyModel, abnormal: PolicyModel, seeds, takeover: str = "drive",
                  rho: float = 0.02, progress=None, **options) -> list[dict]:
    """Per seed, the assisted run's summary beside the unassisted user's on the same stream."""
    from sim.drive import streams

    out = []
    for seed in seeds:
        row = {"seed": seed}
        for mode in (takeover, "none"):
            rng, noise_rng = streams(seed)
            chair.use_stream(rng, noise_rng)
            summary = assist_run(chair, normal, abnormal, rng, mode, rho, **options).summary()
            if mode == "none":
                row["unassisted"] = {"bumps_abnormal": summary["bumps_abnormal"],
                                     "approaches_abnormal": summary["approaches_abnormal"],
                                     "false_alarms": summary["false_alarms"]}
            else:
                row.update(summary)
        out.append(row)
        if progress is not None:
            progress(1)
    return out


def summarise(rows: list[dict]) -> dict:
    """Over seeds: median takeover delay, steps driven by the abnormal user, bumps and approaches in
    the abnormal stretch with and without assistance, false takeovers."""
    delays = np.array([np.inf if r["takeover_delay"] is None else r["takeover_delay"] for r in rows])
    hand = np.array([np.inf if r["hand_back_steps"] is None else r["hand_back_steps"] for r in rows])
    return {
        "seeds": len(rows),
        "median_takeover_delay": float(np.median(delays)),
        "takeover_never": int(np.sum(np.isinf(delays))),
        "mean_abnormal_steps_by_user": float(np.mean([r["abnormal_steps_by_user"] for r in rows])),
        "bumps_abnormal": int(sum(r["bumps_abnormal"] for r in rows)),
        "bumps_abnormal_unassisted": int(sum(r["unassisted"]["bumps_abnormal"] for r in rows)),
        "approaches_abnormal": int(sum(r["approaches_abnormal"] for r in rows)),
        "approaches_abnormal_unassisted": int(sum(r["unassisted"]["approaches_abnormal"] for r in rows)),
        "runs_with_false_takeover": float(np.mean([r["false_takeovers"] > 0 for r in rows])),
        "false_takeovers_per_run": float(np.mean([r["false_takeovers"] for r in rows])),
        "false_takeovers_in_first_10_steps": int(sum(r["false_takeovers_first_10_steps"] for r in rows)),
        "false_takeover_steps_per_run": float(np.mean([r["false_takeover_steps"] for r in rows])),
        "runs_with_false_alarm_unassisted": float(np.mean([r["unassisted"]["false_alarms"] > 0 for r in rows])),
        "median_hand_back_steps": float(np.median(hand)),
    }
