"""When a flight leaves the models' envelope: the error the blocks raise, the reason a run stops.

The detailed simulation's models are valid only inside a domain. Leaving it is a physical
event of the flight (the vehicle pitched to 90 degrees), not a bug, and a block that detects it
raises a :class:`ModelEnvelopeError` subclass, one per way out:

* :class:`GimbalLockError` (kind ``"gimbal_lock"``): ``QuadrotorPlant``'s ZYX Euler kinematics
  at ``|cos theta|`` below ``GIMBAL_LOCK_COS`` (``|theta|`` at pi/2), where they are singular.

A run can also end because the integrator gives up: Drake's error control asks for a step
below its minimum when some state runs away (kind ``"integration_failure"``; block None, as
Drake does not say which). ``ClosedLoop.simulate(stop_on_model_error=True)`` reports it as a
:class:`StopReason` too, so a flight that blows up ends with its logs, never with a traceback.

The load has no such limit any more: ``SlungLoad`` holds it anywhere on its sphere, above the
quad's plane too, or slack inside it (docs/slung_load.md#the-cable-as-it-is).

Nothing else raises these, so ``ClosedLoop.simulate(stop_on_model_error=True)`` can catch
exactly them and let every other exception (a bug) propagate. Drake passes a Python exception
raised inside a ``LeafSystem`` callback (derivatives, outputs, cache entries, discrete updates)
through ``Simulator.AdvanceTo`` unchanged: the same object, its type and attributes kept
(pybind11 carries it across the C++ frames; measured with Drake 1.51, pinned by
``tests/test_closed_loop.py``).

A run stopped this way reports a :class:`StopReason`: the kind, the simulated time, the
subsystem that raised it, and its message.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Literal

__all__ = ["EnvelopeKind", "ModelEnvelopeError", "GimbalLockError", "StopReason"]

#: The ways a flight can leave the models' envelope (:attr:`ModelEnvelopeError.kind`).
EnvelopeKind = Literal["gimbal_lock", "integration_failure"]


class ModelEnvelopeError(RuntimeError):
    """A model was evaluated outside the domain where it is valid (module docstring).

    ``block`` is the name of the Drake system that raised it (its subsystem name in a
    diagram), or None when raised outside a system, e.g. by a plain function.
    """

    kind: ClassVar[EnvelopeKind]

    def __init__(self, message: str, block: str | None = None) -> None:
        super().__init__(message)
        self.block = block

    def in_block(self, name: str) -> ModelEnvelopeError:
        """This error, marked as raised by the system ``name``; for ``raise error.in_block(...)``
        where a system calls a function that cannot know its caller."""
        self.block = name
        return self


class GimbalLockError(ModelEnvelopeError):
    """The ZYX Euler-angle kinematics were evaluated at their singularity, ``|theta| = pi/2``."""

    kind = "gimbal_lock"


@dataclass(frozen=True)
class StopReason:
    """Why a simulation ended before its duration: it left the models' envelope."""

    kind: EnvelopeKind  #: which way out (:data:`EnvelopeKind`)
    time: float         #: simulated time of the evaluation that left the envelope [s]
    block: str | None   #: subsystem that raised the error (e.g. ``"load"``, ``"plant"``)
    message: str        #: the error's own message, with the numbers that left the domain

    @classmethod
    def from_error(cls, error: ModelEnvelopeError, time: float) -> StopReason:
        """The reason for ``error``, raised while evaluating the diagram at ``time`` [s]."""
        return cls(kind=error.kind, time=float(time), block=error.block, message=str(error))

    def as_dict(self) -> dict[str, Any]:
        """The fields for JSON: ``kind``, ``time_s``, ``block``, ``message``."""
        return {"kind": self.kind, "time_s": self.time, "block": self.block,
                "message": self.message}

    def __str__(self) -> str:
        return (f"stopped at t = {self.time:.3f} s, {self.kind} in {self.block!r}: "
                f"{self.message}")
