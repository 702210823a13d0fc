"""The synthetic interaction classes, each modelled on an NTU RGB+D 120 action and keyed
with its NTU code so labels parse exactly as for the real NTU120-AS files."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from marrs.synth.actions import contact, gestures, strikes
from marrs.synth.stage import Stage


@dataclass(frozen=True)
class Action:
    name: str
    code: int  # NTU action code (A058 -> 58); the label is code - 1
    modes: tuple[str, ...]  # the reactor's distinct ways of answering
    distance: tuple[float, float]  # pelvis-to-pelvis distance range [m], for 1.7 m people
    script: Callable[[Stage, np.random.Generator], tuple[str, float]]

    @property
    def label(self) -> int:
        return self.code - 1


ACTIONS: tuple[Action, ...] = (
    Action("punch", 50, ("dodge_left", "dodge_right", "block"), (0.85, 1.0), strikes.punch),
    Action("kick", 51, ("step_back", "step_back_block"), (1.05, 1.3), strikes.kick),
    Action("push", 52, ("one_step", "two_steps"), (0.55, 0.7), strikes.push),
    Action("point", 54, ("look", "look_and_point"), (1.1, 1.6), gestures.point),
    Action("hug", 55, ("over_shoulders", "around_waist"), (0.9, 1.3), contact.hug),
    Action("give", 56, ("right_hand", "left_hand"), (0.7, 0.9), contact.give),
    Action("handshake", 58, ("one_hand", "two_hands"), (0.65, 0.8), contact.handshake),
    Action("high_five", 112, ("mirror", "same_hand", "both_hands"), (0.7, 0.9), contact.high_five),
    Action("cheers", 113, ("drink", "no_drink"), (0.75, 0.95), contact.cheers),
    Action("finger_guessing", 120, ("rock", "paper", "scissors"), (0.8, 1.0), gestures.finger_guessing),
    Action("wave", 23, ("right_hand", "left_hand"), (1.6, 2.6), gestures.wave),
    Action("bow", 35, ("shallow", "deep"), (1.1, 1.6), gestures.bow),
)
BY_NAME = {a.name: a for a in ACTIONS}
BY_LABEL = {a.label: a for a in ACTIONS}


def action(name: str) -> Action:
    try:
        return BY_NAME[name]
    except KeyError:
        raise KeyError(f"unknown action {name!r}; actions are: {', '.join(BY_NAME)}") from None
