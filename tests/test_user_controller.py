"""A user's controller (lyapmj.Controller, ``module:Class``): it runs in the
same loop and reference as the built-in ones and is judged by the same
verdicts; a controller that does not import, does not implement the
protocol, or gives an unusable u is refused or judged, never a traceback."""

import copy
import json
import textwrap

import numpy as np
import pytest
from helpers import lyapmj, lyapmj_here

from lyapmj import Controller, physics
from lyapmj.studies import experiment
from lyapmj.reference import integrate as kinematic
from lyapmj.scenarios import scenario
from lyapmj.scenarios.controller import LyapunovController
from lyapmj.errors import ScenarioError
from lyapmj.output import files

EXAMPLE = "experiments.user_controller:Attraction"


def _module(tmp_path, body, name="mine.py"):
    f = tmp_path / name
    f.write_text("import numpy as np\nfrom lyapmj import Controller\n\n" + textwrap.dedent(body))
    return f


THESIS_IN_PYTHON = """
from lyapmj.scenarios.controller import LyapunovController

class Thesis(Controller):
    # the thesis's law called from Python: the same u, by the protocol's path
    def __init__(self, potential, alpha):
        super().__init__(potential, alpha)
        self.law = LyapunovController(potential, alpha)

    def u(self, t, q, v):
        return self.law.u(t, q, v)

    def V(self, q, v):
        return self.law.V(q, v)
"""


NUMPY_THESIS = """
class Thesis(Controller):
    # the thesis's law in plain numpy, from V = |v|^2 / 2 + P, P = F (1 + sum_i beta_i / W_i):
    # dV/dt = v . (u + A^T grad P), so u = -alpha v - A(q)^T grad P gives -sum alpha_j v_j^2, with
    # grad P = grad F (1 + sum_i beta_i / W_i) - F sum_i beta_i grad W_i / W_i^2
    def terms(self, q, v):
        Q = np.asarray(q, float)[None]
        F, gF = self.potential.attraction(Q)
        W, dW = self.potential.margins(Q)
        b, A = self.potential.beta, self.robot.A(Q)[0]
        gP = gF[0] * (1 + np.sum(b / W[0])) - F[0] * (b / W[0] ** 2) @ dW[0]
        return -self.alpha * np.asarray(v, float), -A.T @ gP

    def u(self, t, q, v):
        damping, push = self.terms(q, v)
        return damping + push

    def V(self, q, v):
        Q = np.asarray(q, float)[None]
        F, _ = self.potential.attraction(Q)
        W, _ = self.potential.margins(Q)
        return 0.5 * float(np.dot(v, v)) + float(F[0] * (1 + np.sum(self.potential.beta / W[0])))
"""


@pytest.mark.parametrize("name", ["arm-rectangle", "diffdrive-1"])
def test_the_thesiss_law_written_in_numpy_is_the_compiled_law_to_rounding(tmp_path, name):
    """The law as the docs state it, in numpy (NUMPY_THESIS), against the
    compiled core: u at every state of a physics run agrees to 10^3 eps of
    the sum of its terms' magnitudes (the two add the same terms in another
    order); the runs agree within 10^3 times how far the compiled run moves
    when its start moves by 4 eps (each of the 600 steps rounds once more),
    and V along them is the thesis's V = |v|^2 / 2 + P."""
    f = _module(tmp_path, NUMPY_THESIS)
    compiled = scenario.load(name)
    mine = scenario.load(name, changes={"controller.kind": f"{f}:Thesis"})
    assert not mine.controller.compiled
    a = physics.simulate(compiled, 0.6)
    eps = np.finfo(float).eps
    for q, v, u in zip(a.q[::20], a.v[::20], a.u[::20]):
        damping, push = mine.controller.terms(q, v)
        scale = np.abs(damping) + np.abs(push) + 1.0
        assert np.all(np.abs(mine.controller.u(0.0, q, v) - u) <= 1e3 * eps * scale)
        assert mine.controller.V(q, v) == pytest.approx(compiled.controller.V(q, v), rel=1e3 * eps)
    b = physics.simulate(mine, 0.6)
    nudged = copy.copy(compiled)
    nudged.q0 = compiled.q0 + 4 * eps * np.maximum(np.abs(compiled.q0), 1)
    c = physics.simulate(nudged, 0.6)
    assert len(a.t) == len(b.t) == len(c.t)
    for key in ("q", "v"):
        tol = 1e3 * np.max(np.abs(getattr(c, key) - getattr(a, key))) + 1e3 * eps
        assert np.max(np.abs(getattr(b, key) - getattr(a, key))) <= tol, key


@pytest.mark.parametrize("name, changes", [
    ("arm-rectangle", {}),
    ("diffdrive-1", {"physics.obs_delay": 3, "physics.act_delay": 2, "physics.obs_noise": 1e-3,
                     "physics.control_period": 2}),
])
def test_a_law_in_python_is_the_compiled_loop_state_for_state(tmp_path, name, changes):
    """The loop's path for a law in Python (``_run_python_law``) is the compiled
    loop's (``_run``) bit for bit where u is the same function (the compiled
    law called from Python): the plumbing, under delays, noise and a held u
    too. The law itself written independently: the test above."""
    f = _module(tmp_path, THESIS_IN_PYTHON)
    compiled = scenario.load(name, changes=changes)
    mine = scenario.load(name, changes={**changes, "controller.kind": f"{f}:Thesis"})
    assert not mine.controller.compiled and compiled.controller.compiled
    a, b = physics.simulate(compiled, 0.6), physics.simulate(mine, 0.6)
    for key in ("t", "q", "v", "u", "V", "W"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    np.testing.assert_array_equal(a.physics.computed_u, b.physics.computed_u)
    assert (a.left_domain, a.diverged) == (b.left_domain, b.diverged)


@pytest.mark.parametrize("name", ["diffdrive-1", "arm-moving-obstacle"])
def test_a_law_in_python_has_the_compiled_reference_to_tolerance(tmp_path, name):
    """Radau on the law in Python ends where the compiled reference ends."""
    f = _module(tmp_path, THESIS_IN_PYTHON)
    compiled = scenario.load(name)
    mine = scenario.load(name, changes={"controller.kind": f"{f}:Thesis"})
    a = kinematic.integrate(compiled.controller, compiled.q0, compiled.v0, 0.5)
    b = kinematic.integrate(mine.controller, mine.q0, mine.v0, 0.5)
    assert b.t[-1] == pytest.approx(0.5) and b.diverged is None and b.left_domain is None
    np.testing.assert_allclose(b.q[-1], a.q[-1], atol=1e-7)
    np.testing.assert_allclose(b.v[-1], a.v[-1], atol=1e-6)
    np.testing.assert_allclose(b.V, [mine.controller.V(q, v) for q, v in zip(b.q, b.v)], rtol=1e-12)


def test_the_worked_example_descends_its_own_V_in_both_engines():
    """The attraction alone: dV/dt = -sum alpha_j v_j^2 for V = |v|^2/2 + F,
    so V never rises along its reference; it is judged and named."""
    s = scenario.load("diffdrive-1", changes={"controller.kind": EXAMPLE})
    q = s.q0 + 0.1
    v = np.linspace(-0.3, 0.4, len(s.v0))
    u = s.controller.u(0.0, q, v)
    A = s.robot.A(q[None])[0]
    h = 1e-6
    dV = (s.controller.V(q + h * A @ v, v + h * u) - s.controller.V(q - h * A @ v, v - h * u)) / (2 * h)
    assert dV == pytest.approx(-(s.controller.alpha * v * v).sum(), rel=1e-5)
    res = experiment.run(s, duration=2.0, search=False)
    for e, m in res.metrics.items():
        assert m["controller"] == {"kind": EXAMPLE}
        assert m["verdicts"]["V_non_increasing"]["ok"], (e, m["verdicts"]["V_non_increasing"])


@pytest.mark.parametrize("body, says", [
    ("class Bad(Controller):\n    def u(self, t, q, v):\n        return np.zeros(len(v) + 1)\n", "u of shape"),
    ("class Bad(Controller):\n    def u(self, t, q, v):\n        return np.full(len(v), np.nan) if t >= 0.1 "
     "else np.zeros(len(v))\n", "non-finite u"),
    ("class Bad(Controller):\n    def u(self, t, q, v):\n        if t >= 0.1:\n            raise "
     "ZeroDivisionError('boom')\n        return np.zeros(len(v))\n", "the controller raised ZeroDivisionError: boom"),
    ("class Bad(Controller):\n    def u(self, t, q, v):\n        return ['a'] * len(v) if t >= 0.1 "
     "else np.zeros(len(v))\n", "u that is not numbers"),
    ("class Bad(Controller):\n    def u(self, t, q, v):\n        return None if t >= 0.1 else np.zeros(len(v))\n",
     "u of shape ()"),
])
def test_an_unusable_u_is_a_verdict_with_its_time_in_both_engines(tmp_path, body, says):
    """A u that is not (nv,) finite numbers, or a controller that raises,
    ends the run as a verdict in both engines: completed fails with the
    reason (the exception's type and message), at its time; the traceback of
    a controller that raised is written beside the run for its author."""
    f = _module(tmp_path, body)
    s = scenario.load("arm-rectangle", changes={"controller.kind": f"{f}:Bad"})
    res = experiment.run(s, duration=0.5, search=False)
    for e, m in res.metrics.items():
        d = m["diverged"]
        assert d is not None and says in d["reason"] and d["undefined"], (e, d)
        v = m["verdicts"]["completed"]
        assert v["outcome"] == "fails" and says in v["detail"], (e, v)
        assert m["verdicts"]["contact_free"]["outcome"] == "not shown", e
        assert d["time"] == (0.0 if "zeros(len(v) + 1)" in body else pytest.approx(0.1, abs=0.003)), (e, d)
    files.write_result(res, tmp_path / "out", figures=False)
    for e in res.metrics:
        tb = tmp_path / "out" / e / "controller-error.txt"
        assert tb.exists() == ("raised" in says), e
        if "raised" in says:
            assert "ZeroDivisionError: boom" in tb.read_text() and "Traceback" in tb.read_text()


def test_a_bug_in_lyapmj_itself_is_not_taken_for_the_controllers(tmp_path, monkeypatch):
    """Only the user's u is guarded: an error of lyapmj's own shows its traceback."""
    f = _module(tmp_path, "class Fine(Controller):\n    def u(self, t, q, v):\n        return -v\n")
    s = scenario.load("arm-rectangle", changes={"controller.kind": f"{f}:Fine"})

    def broken(*a, **k):
        raise KeyError("lyapmj's own")
    monkeypatch.setattr(type(s.robot), "A", broken)
    with pytest.raises(KeyError, match="lyapmj's own"):
        kinematic.integrate(s.controller, s.q0, s.v0, 0.1)


def test_ctrl_c_in_a_law_in_python_stops_the_physics_run_and_is_raised(tmp_path):
    """A law in Python runs behind a C callback, which cannot raise: a
    KeyboardInterrupt in it (Ctrl-C) ends the compiled loop at that sample
    and is raised to the caller, not swallowed and the run gone on."""
    f = _module(tmp_path, """
    class Interrupted(Controller):
        calls = 0

        def u(self, t, q, v):
            type(self).calls += 1
            if type(self).calls == 11:
                raise KeyboardInterrupt
            return -v
    """)
    s = scenario.load("arm-wall", changes={"controller.kind": f"{f}:Interrupted"})
    with pytest.raises(KeyboardInterrupt):
        physics.simulate(s, 1.0)
    assert type(s.controller).calls == 11                  # none after it


def test_a_signal_while_the_compiled_part_runs_stops_a_law_in_python_too(tmp_path):
    """A signal's exception raised where no law runs (between calls, at the
    callback's entry: ctypes would print and drop it) stops the run too."""
    import signal
    import threading
    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signals are set on the main thread only")
    f = _module(tmp_path, """
    class Slow(Controller):
        calls = 0

        def u(self, t, q, v):
            type(self).calls += 1
            return -v
    """)
    s = scenario.load("arm-wall", changes={"controller.kind": f"{f}:Slow"})
    scene = physics.Scene(s)
    physics.simulate(s, 0.01, scene)                           # (compiled before the clock starts)
    type(s.controller).calls = 0
    old = signal.signal(signal.SIGALRM, signal.default_int_handler)
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.3)
        with pytest.raises(KeyboardInterrupt):
            physics.simulate(s, 200.0, scene)                  # 200 000 steps: far longer than 0.3 s
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    assert 0 < type(s.controller).calls < 200_000


@pytest.mark.parametrize("kind, says", [
    ("no_such_module_anywhere:C", "does not import: ModuleNotFoundError"),
    ("{f}:Missing", "has no Missing"),
    ("{f}:NotOne", "does not implement the protocol"),
    ("{f}:NoU", "does not implement the protocol"),
    ("{f}:Breaks", "cannot be built: RuntimeError: no"),
    ("{f}:NoSuper", "does not call Controller.__init__"),
    ("{broken}:C", "does not import: SyntaxError"),
    ("nothing.py:C", "no file nothing.py"),
    ("mod:not an identifier", "is not module:Class"),
])
def test_a_controller_that_cannot_be_used_is_refused_naming_the_field(tmp_path, kind, says):
    f = _module(tmp_path, """
        class NotOne:
            def u(self, t, q, v):
                return v
        class NoU(Controller):
            pass
        class Breaks(Controller):
            def __init__(self, potential, alpha):
                raise RuntimeError("no")
            def u(self, t, q, v):
                return v
        class NoSuper(Controller):
            def __init__(self, potential, alpha):
                pass
            def u(self, t, q, v):
                return v
        """)
    broken = tmp_path / "broken.py"
    broken.write_text("def (:\n")
    with pytest.raises(ScenarioError, match="controller.kind") as e:
        scenario.load("arm-wall", changes={"controller.kind": kind.format(f=f, broken=broken)})
    assert says in str(e.value)


def test_the_command_line_refuses_a_bad_controller_in_one_line_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "out"
    for args in (["run", "arm-wall", "--controller", "no_such_module_anywhere:C"],
                 ["compare", "arm-wall", "--controllers", "lbcs,lbcs"],
                 ["compare", "arm-wall", "--controllers", "lbcs,pid"],
                 ["validate", "arm-wall", "--controllers", "lbcs,no_such_module_anywhere:C"]):
        rc, _, stderr = lyapmj_here(capsys, *args, "--out", str(out))
        lines = stderr.strip().splitlines()
        assert rc == 2 and len(lines) == 1 and lines[0].startswith("lyapmj: error:"), (args, stderr)
        assert ("controller" in lines[0]), lines[0]
        assert not out.exists()


def test_a_user_controller_runs_from_the_command_line_and_is_named(tmp_path):
    out = tmp_path / "out"
    r = lyapmj("run", "diffdrive-1", "--controller", EXAMPLE, "--duration", "1", "--no-figures", "--no-search",
               "--out", str(out))
    assert r.returncode == 0, r.stderr
    m = json.loads((out / "physics" / "metrics.json").read_text())
    assert m["controller"] == {"kind": EXAMPLE} and m["changes"] == {"controller.kind": EXAMPLE}


def test_a_sweep_of_a_law_in_python_steps_it_alone_in_a_batch(tmp_path):
    """A batched chunk runs a law in Python through its own loop: the same rows."""
    from lyapmj.studies import sweep
    spec = sweep.Spec("diffdrive-1", vary=(sweep.parse_axis("gains.alpha.v_R=100:150:2", "--vary"),), duration=0.5,
                      engine="physics", fixed={"controller.kind": EXAMPLE})
    alone, batched = sweep.run_chunk(spec, 0, 2), sweep.run_chunk(spec, 0, 2, batch=True)
    assert len(alone) == 2 and all(r["refused"] is None for r in alone)
    assert alone == batched


def test_the_built_in_controller_is_one_implementation_of_the_protocol():
    s = scenario.load("arm-rectangle")
    assert isinstance(s.controller, Controller) and isinstance(s.controller, LyapunovController)
    q, v = s.q0, np.linspace(0.1, 0.3, len(s.v0))
    np.testing.assert_array_equal(s.controller.u(0.0, q, v), s.controller.evaluate(q[None], v[None])["u"][0])
    assert s.controller.V(q, v) == s.controller.evaluate(q[None], v[None])["V"][0]


def test_a_law_in_python_hands_over_to_the_fallback_as_the_compiled_loop_does(tmp_path):
    """Past the exit (arm-rectangle's physics leaves D(V) at t = 0.012, W17)
    the law in Python is not asked again: brake, state for state the
    compiled loop's. (THESIS_IN_PYTHON is the quadratic law: a scenario of
    that kinetic term.)"""
    f = _module(tmp_path, THESIS_IN_PYTHON)
    changes = {"physics.outside_domain": "brake"}
    compiled = scenario.load("arm-rectangle", changes=changes)
    mine = scenario.load("arm-rectangle", changes={**changes, "controller.kind": f"{f}:Thesis"})
    a, b = physics.simulate(compiled, 1.5), physics.simulate(mine, 1.5)
    assert a.fallback is not None and a.fallback == b.fallback
    for key in ("t", "q", "v", "u"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
