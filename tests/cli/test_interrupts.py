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


def test_ctrl_c_while_plotting_says_the_results_are_complete(tmp_path, monkeypatch, capsys):
    """The run's results.json is written before its plots: Ctrl-C there keeps it whole and
    says which command writes the plots."""
    import json

    from fleetcal.cli.main import main
    from fleetcal.experiments import plots

    def stopped(doc, out):
        raise KeyboardInterrupt

    monkeypatch.setattr(plots, "write_all", stopped)
    out = tmp_path / "o"
    argv = ["run", "quickstart", "--episodes", "1", "--calibrators", "lm", "--out", str(out)]
    assert main(argv) == 130
    err = " ".join(capsys.readouterr().err.split())
    assert "interrupted while writing the plots" in err and f"fleetcal report {out}" in err
    assert len(json.loads((out / "results.json").read_text())["episodes"]) == 1
