"""Whether a command's interrupts are held back because its outputs are being put in
place: from the first output moved over its target on, the command ends as it would
have (the rest of its outputs, the record of what it wrote), so that a signal never
leaves a set of outputs half replaced, or an output in place that is reported as not
written. The command line arms it (:func:`ebd.cli.signals.handled`); elsewhere (the
editor) nothing is held."""
from __future__ import annotations

_state = {"armed": False, "holding": False}


def arm(on: bool) -> None:
    """Hold interrupts back from the first commit on (``on``), or never; either way, none
    is held now."""
    _state.update(armed=on, holding=False)


def committing() -> None:
    """Called as an output is moved over its target: from now on, interrupts are held."""
    if _state["armed"]:
        _state["holding"] = True


def holding() -> bool:
    """Whether interrupts are held back now."""
    return _state["holding"]
