"""Interrupts that CasADi swallows are not lost (lce_ctrl/interrupts.py)."""

from __future__ import annotations

import os
import threading
import signal
import time

import pytest

from lce_ctrl.cli.outdir import staged_out
from lce_ctrl.interrupts import check_interrupt, interrupt_requested, interrupts_raise


def _swallowed_sigterm() -> None:
    """What CasADi does now and then: the KeyboardInterrupt raised in its call never reaches the caller."""
    try:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.5)  # the handler runs here
        pytest.fail("SIGTERM did not raise KeyboardInterrupt")
    except KeyboardInterrupt:
        pass


def test_a_swallowed_interrupt_is_raised_at_the_next_check():
    with interrupts_raise():
        check_interrupt()  # nothing yet
        _swallowed_sigterm()
        assert interrupt_requested()
        with pytest.raises(KeyboardInterrupt):
            check_interrupt()
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # restored
    assert not interrupt_requested()
    check_interrupt()  # outside a block it never raises


def test_an_interrupt_noted_in_an_outer_block_survives_an_inner_one():
    """``compare all`` runs the random suite's own block inside its own: the inner block cleared the
    flag on entry and exit, so a Ctrl-C swallowed before it was lost for the outer one."""
    with interrupts_raise():
        _swallowed_sigterm()
        with interrupts_raise():
            assert interrupt_requested()
        assert interrupt_requested()
        with pytest.raises(KeyboardInterrupt):
            check_interrupt()
    assert not interrupt_requested()
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL


def test_a_run_folder_is_not_moved_in_after_a_swallowed_interrupt(tmp_path):
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        with staged_out(out, lambda p: None) as stage:
            (stage / "metrics.json").write_text("{}")
            _swallowed_sigterm()
    assert not out.exists()


def test_the_simulator_stops_at_the_step_after_a_swallowed_interrupt(law):
    from lce_ctrl.config import load_scenario
    from lce_ctrl.core import make_core
    from lce_ctrl.sim.runner import simulate

    core = make_core("casadi64", law)
    steps = []
    real_step = core.step

    def step(u, x):
        steps.append(1)
        if len(steps) == 5:
            _swallowed_sigterm()
        return real_step(u, x)

    core.step = step
    with interrupts_raise(), pytest.raises(KeyboardInterrupt):
        simulate(law, core, load_scenario("fig8"), progress=False)
    assert len(steps) == 5


def _swallowed_sigint() -> None:
    try:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.5)
        pytest.fail("SIGINT did not raise KeyboardInterrupt")
    except KeyboardInterrupt:
        pass


def test_a_tool_whose_ctrl_c_was_swallowed_exits_130(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    script = tmp_path / "tool.py"
    script.write_text(
        "import os, signal, sys, time\n"
        f"sys.path.insert(0, {str(Path(__file__).resolve().parents[1])!r})\n"
        "from lce_ctrl.interrupts import run_tool\n"
        "def main():\n"
        "    try:\n"
        "        os.kill(os.getpid(), signal.SIGINT); time.sleep(0.5)\n"
        "    except KeyboardInterrupt:\n"
        "        pass  # as CasADi now and then does\n"
        "    print('finished anyway')\n"
        "    return 0\n"
        "run_tool(main)\n")
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 130 and r.stderr.strip() == "tool.py: interrupted", (r.returncode, r.stderr)


def test_lce_codegen_writes_nothing_after_a_ctrl_c_swallowed_while_building(tmp_path, monkeypatch, capsys):
    import lce_ctrl.law.default as default
    from lce_ctrl.cli.codegen import main as codegen_main

    real = default.build_step

    def build_and_swallow(cfg, modules):
        law = real(cfg, modules)
        _swallowed_sigint()
        return law

    monkeypatch.setattr(default, "build_step", build_and_swallow)
    assert codegen_main(["--out", str(tmp_path / "gen")]) == 130
    assert "lce-codegen: interrupted" in capsys.readouterr().err
    assert not (tmp_path / "gen").exists() or not any((tmp_path / "gen").iterdir())


def test_an_interrupt_just_before_the_hold_leaves_no_staging_folder(tmp_path, monkeypatch):
    import contextlib

    from lce_ctrl.cli import outdir

    @contextlib.contextmanager
    def signal_before_the_mask():
        raise KeyboardInterrupt  # a SIGTERM that landed after the last check, before the block took effect
        yield

    monkeypatch.setattr(outdir, "interrupts_held", signal_before_the_mask)
    out = tmp_path / "run"
    out.mkdir()
    (out / "metrics.json").write_text("old")
    with pytest.raises(KeyboardInterrupt):
        with outdir.staged_out(out, lambda p: None) as stage:
            (stage / "metrics.json").write_text("{}")
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json"]  # no .partial-* left
    assert (out / "metrics.json").read_text() == "old"


def test_a_hold_leaves_an_earlier_block_in_place():
    from lce_ctrl.interrupts import interrupts_held

    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        with interrupts_held():
            pass
        assert signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, set())  # was unblocked
        assert signal.SIGTERM not in signal.pthread_sigmask(signal.SIG_BLOCK, set())
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def test_an_interrupted_run_into_a_new_nested_folder_leaves_none_of_it(tmp_path):
    # --out runs/new/a: the interrupted run removed a but left runs/new behind
    out = tmp_path / "runs" / "new" / "a"
    (tmp_path / "runs").mkdir()
    (tmp_path / "runs" / "keep.txt").write_text("other")
    with pytest.raises(KeyboardInterrupt):
        with staged_out(out, lambda p: None) as stage:
            (stage / "metrics.json").write_text("{}")
            raise KeyboardInterrupt
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == ["keep.txt"]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_during_a_hold_stays_pending_and_arrives_when_it_ends(sig):
    """The renames inside a hold are never cut in two: the signal waits, then raises at the hold's end.

    Sent to this thread (``pthread_kill``), so no other thread of the test process can take it.
    """
    import threading

    from lce_ctrl.interrupts import interrupts_held

    body_finished = False
    with interrupts_raise(), pytest.raises(KeyboardInterrupt):
        with interrupts_held():
            signal.pthread_kill(threading.get_ident(), sig)
            assert sig in signal.sigpending()  # held, not delivered
            body_finished = True
    assert body_finished
    assert sig not in signal.sigpending()  # delivered once the hold ended


def _custom_handler(signum: int, frame: object) -> None:
    """A handler a program installed itself (never called: the test sends no signal)."""


@pytest.mark.parametrize("sig, handler", [(signal.SIGINT, signal.SIG_IGN), (signal.SIGINT, _custom_handler),
                                          (signal.SIGTERM, signal.SIG_IGN), (signal.SIGTERM, _custom_handler)])
def test_a_handler_the_program_set_itself_is_left_in_place(sig, handler):
    """Only default handlers are replaced: a pool worker that ignores SIGINT (the parent handles
    Ctrl-C) or a program with its own SIGTERM handler keeps it inside the block."""
    old = signal.signal(sig, handler)
    try:
        with interrupts_raise():
            assert signal.getsignal(sig) is handler
        assert signal.getsignal(sig) is handler
    finally:
        signal.signal(sig, old)


def _on_another_thread(body) -> object:
    """What ``body()`` returns when run on a thread that is not the main one (or what it raised)."""
    import threading

    seen: list[object] = []

    def worker() -> None:
        try:
            seen.append(body())
        except BaseException as exc:  # noqa: BLE001  (reported by the caller's assertion)
            seen.append(exc)

    t = threading.Thread(target=worker)
    t.start()
    t.join()
    return seen[0]


def test_a_block_on_another_thread_runs_and_changes_no_handler():
    """Python installs handlers only on the main thread: elsewhere the block is run as it is."""
    def body() -> object:
        with interrupts_raise():
            return signal.getsignal(signal.SIGTERM)

    assert _on_another_thread(body) is signal.SIG_DFL


def _tool_script(tmp_path, body: str):
    """A tools/-style script whose ``main`` is ``body`` (indented), run through ``run_tool``."""
    from pathlib import Path

    script = tmp_path / "tool.py"
    script.write_text(
        "import sys\n"
        f"sys.path.insert(0, {str(Path(__file__).resolve().parents[1])!r})\n"
        "from lce_ctrl.interrupts import run_tool\n"
        "def main():\n" + "".join(f"    {line}\n" for line in body.splitlines()) +
        "run_tool(main)\n")
    return script


def test_a_tool_exits_with_the_status_its_main_returns(tmp_path):
    import subprocess
    import sys

    r = subprocess.run([sys.executable, str(_tool_script(tmp_path, "print('done')\nreturn 3"))],
                       capture_output=True, text=True, timeout=60)
    assert (r.returncode, r.stdout, r.stderr) == (3, "done\n", "")


def test_a_tool_whose_short_output_goes_into_a_closed_pipe_stops_quietly(tmp_path):
    """One short line stays in the buffer until the flush: ``tool | head -0`` must still be quiet, status 141
    (the interpreter's last flush printed 'Exception ignored ... BrokenPipeError' and exited 120)."""
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}  # a pipe's stdout is block-buffered
    r, w = os.pipe()
    os.close(r)
    try:
        p = subprocess.run([sys.executable, str(_tool_script(tmp_path, "print('one line')\nreturn 0"))],
                           stdout=w, stderr=subprocess.PIPE, text=True, env=env, timeout=60)
    finally:
        os.close(w)
    assert (p.returncode, p.stderr) == (141, "")


def test_deferred_interrupts_note_a_ctrl_c_and_raise_it_when_delivered():
    """What run_tool needs around Popen: the Ctrl-C is not raised while the child starts, but right after."""
    from lce_ctrl.interrupts import DeferredInterrupts

    with interrupts_raise():  # SIGTERM raises KeyboardInterrupt too: both are deferred
        handlers = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
        deferred = DeferredInterrupts()
        signal.raise_signal(signal.SIGTERM)
        signal.raise_signal(signal.SIGINT)
        noted_only = True  # reached: neither raised
        with pytest.raises(KeyboardInterrupt):
            deferred.deliver()
        assert noted_only and (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == handlers
        assert interrupt_requested()  # interrupts_raise's handler ran (the first noted: SIGTERM)
        deferred.deliver()  # once only


def test_deferred_interrupts_leave_default_and_ignored_signals_as_they_are():
    """SIGTERM at SIG_DFL still ends the process, SIGINT at SIG_IGN is still ignored: only Python handlers
    are deferred (nothing is sent here)."""
    from lce_ctrl.interrupts import DeferredInterrupts

    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
        deferred = DeferredInterrupts()
        assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == (signal.SIG_IGN, signal.SIG_DFL)
        deferred.deliver()
    finally:
        signal.signal(signal.SIGINT, old)


def test_deferred_interrupts_without_a_signal_deliver_nothing():
    from lce_ctrl.interrupts import DeferredInterrupts

    deferred = DeferredInterrupts()
    assert signal.getsignal(signal.SIGINT) is not signal.default_int_handler  # deferred
    deferred.deliver()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_deferred_interrupts_on_another_thread_change_no_handler():
    """run_tool on a worker thread: Python runs handlers on the main thread only, so there is nothing to defer."""
    from lce_ctrl.interrupts import DeferredInterrupts

    def body() -> object:
        deferred = DeferredInterrupts()
        handler = signal.getsignal(signal.SIGINT)
        deferred.deliver()
        return handler

    assert _on_another_thread(body) is signal.default_int_handler


def test_compare_all_stops_after_a_ctrl_c_swallowed_in_an_experiment(tmp_path, monkeypatch, capsys):
    """``compare all`` ran outside any block: a Ctrl-C that CasADi dropped during fig8 was lost, and
    every experiment and the random suite ran on to a results page and exit 0."""
    from lce_ctrl.cli.bench import main as bench_main
    from lce_ctrl.compare import results

    real = results.run_experiment
    ran: list[str] = []

    def swallowed_in_the_first(name, *args, **kwargs):
        ran.append(name)
        if len(ran) == 1:
            try:
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.5)  # the handler runs here
            except KeyboardInterrupt:
                pass  # what CasADi's call does now and then
        return real(name, *args, **kwargs)

    monkeypatch.setattr(results, "run_experiment", swallowed_in_the_first)
    assert bench_main(["compare", "all", "--out", str(tmp_path / "all"), "--seeds", "2", "--quiet"]) == 130
    assert len(ran) == 1  # stopped in the first experiment
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_while_a_block_sets_up_leaves_no_handler_and_no_open_block(monkeypatch, sig):
    """A SIGTERM right after its handler went in (or a Ctrl-C right after SIGINT's) raised out of the
    block's set-up, before its ``try``: the handler stayed installed for good, and the block stayed
    counted as open, so an outermost block no longer cleared the flag at its end (check_interrupt
    raised outside any block)."""
    import lce_ctrl.interrupts as interrupts

    real = signal.signal

    def a_signal_right_after_the_install(signum, handler):
        previous = real(signum, handler)
        if signum == sig and handler is interrupts._raise_interrupt:
            signal.pthread_kill(threading.get_ident(), sig)  # arrives as soon as its handler is in
        return previous

    monkeypatch.setattr(signal, "signal", a_signal_right_after_the_install)
    try:
        with pytest.raises(KeyboardInterrupt):
            with interrupts_raise():
                pytest.fail("the block's body ran")
        monkeypatch.undo()
        assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == (
            signal.default_int_handler, signal.SIG_DFL)
        with interrupts_raise():
            _swallowed_sigterm()
        assert not interrupt_requested()
        check_interrupt()  # outside any block
    finally:  # whatever the outcome, leave the process as the other tests expect it
        monkeypatch.undo()
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        interrupts._depth, interrupts._requested = 0, False


def test_an_interrupt_casadi_turned_into_a_system_error_is_an_interrupt_again(law):
    """A SIGTERM raised while CasADi's SWIG code ran came back once as ``SystemError: ... returned
    a result with an exception set`` caused by the KeyboardInterrupt (a CI run: `lce-bench run
    --link direct` then exited 1 with a traceback instead of 130): the casadi64 core raises it
    as the KeyboardInterrupt it was; other SystemErrors pass."""
    import numpy as np

    from lce_ctrl.core.casadi64 import CasadiCore
    from lce_ctrl.interrupts import is_mangled_interrupt

    def mangled(*_a):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as ki:
            raise SystemError("<method 'get' of 'dict' objects> returned a result with an exception set") from ki

    def other(*_a):
        raise SystemError("something else")

    core = CasadiCore(law)
    u, x = np.zeros(law.inputs.size), np.zeros(law.state.size)
    core._eval = mangled
    with pytest.raises(KeyboardInterrupt):
        core.step(u, x)
    core._eval = other
    with pytest.raises(SystemError, match="something else"):
        core.step(u, x)
    assert is_mangled_interrupt(KeyboardInterrupt()) and not is_mangled_interrupt(ValueError())
    loop = ValueError("a")
    loop.__context__ = loop        # a cycle in the chain ends the walk
    assert not is_mangled_interrupt(loop)


def test_the_commands_report_a_mangled_interrupt_as_interrupted(monkeypatch, capsys):
    """The same at the top of lce-bench and lce-codegen: status 130 and one line, not a traceback;
    a SystemError of another cause still surfaces."""
    from lce_ctrl.cli import bench, codegen

    def mangled(*_a, **_k):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as ki:
            raise SystemError("returned a result with an exception set") from ki

    monkeypatch.setattr(bench, "cmd_list", mangled)
    assert bench.main(["list"]) == 130 and capsys.readouterr().err.strip() == "lce-bench: interrupted"
    monkeypatch.setattr(codegen, "_main", mangled)
    assert codegen.main(["--out", "x"]) == 130 and capsys.readouterr().err.strip() == "lce-codegen: interrupted"
    monkeypatch.setattr(codegen, "_main", lambda *_a: (_ for _ in ()).throw(SystemError("other")))
    with pytest.raises(SystemError, match="other"):
        codegen.main(["--out", "x"])
