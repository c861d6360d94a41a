"""A Ctrl-C is known as one also when compiled code wrapped it in a SystemError."""

from fleetcal.cli.interrupts import interrupted


def _wrapped() -> SystemError:
    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as inner:
            raise SystemError("returned a result with an exception set") from inner
    except SystemError as outer:
        try:
            raise SystemError(
                "CPUDispatcher(...) returned a result with an exception set"
            ) from outer
        except SystemError as top:
            return top


def test_an_interrupt_under_two_system_errors_is_an_interrupt():
    assert interrupted(KeyboardInterrupt()) and interrupted(_wrapped())


def test_other_errors_are_not():
    assert not interrupted(SystemError("a real one")) and not interrupted(None)
    try:
        raise SystemError("x") from ValueError("y")
    except SystemError as exc:
        assert not interrupted(exc)
