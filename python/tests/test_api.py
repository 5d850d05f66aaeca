"""The package's API over core: experiments, replace, errors, specs,
identification, analysis, tuning, the GIL."""

from __future__ import annotations

import inspect
import types
import pickle
import threading
import time

import numpy as np
import pytest

import piezolab
from piezolab import ConfigError

from conftest import GOLDEN

SHORT_NOMINAL = """
[run]
duration_s = 0.1
steady_state_from_s = 0.05
[stage]
preset = "nominal"
"""


# -- experiments --------------------------------------------------------------


def test_dict_round_trip_is_the_same_experiment():
    exp = piezolab.Experiment.from_file(GOLDEN / "experiment.toml")
    d = exp.to_dict()
    assert set(d) == {"run", "stage", "reference", "controller"}
    assert d["controller"]["kind"] == "pid" and d["controller"]["kp"] == 0.1
    assert piezolab.Experiment.from_dict(d) == exp
    assert pickle.loads(pickle.dumps(exp)) == exp


def test_replace_gives_a_new_validated_experiment_and_leaves_the_original():
    exp = piezolab.Experiment.from_file(GOLDEN / "experiment.toml")
    before = exp.to_json()
    new = exp.replace({"controller.kp": 0.2, "stage.seed": 3})
    assert exp.to_json() == before
    d = new.to_dict()
    assert d["controller"]["kp"] == 0.2 and d["stage"]["seed"] == 3
    assert d["controller"]["ki"] == 0.75  # the rest as it was
    assert new.run(trace=False).digest != exp.run(trace=False).digest
    # The same change written in the file gives the same run.
    text = (GOLDEN / "experiment.toml").read_text().replace("kp = 0.1", "kp = 0.2").replace("seed = 1", "seed = 3")
    assert piezolab.Experiment.from_toml(text).run(trace=False).digest == new.run(trace=False).digest


def test_replace_a_whole_table_and_a_list_element():
    exp = piezolab.Experiment.default()
    dsmc = exp.replace({"controller": {"kind": "dsmc", "lambda": 0.5}})
    assert dsmc.controller == "dsmc" and dsmc.to_dict()["controller"]["lambda"] == 0.5
    with_force = exp.replace({"stage.disturbance": [{"kind": "step", "at_s": 1.0, "amplitude_um": 0.5}]})
    moved = with_force.replace({"stage.disturbance.0.at_s": 1.5})
    assert moved.to_dict()["stage"]["disturbance"][0]["at_s"] == 1.5
    assert with_force.to_dict()["stage"]["disturbance"][0]["at_s"] == 1.0


def test_replace_takes_numpy_values():
    exp = piezolab.Experiment.default()
    a = exp.replace({"controller.kp": np.float64(0.25), "stage.seed": np.int64(4)})
    b = exp.replace({"controller.kp": 0.25, "stage.seed": 4})
    assert a == b


# -- errors -------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, path, message",
    [
        # README's examples of the refusal line `hw-bridge: <message>`.
        ("[run]\nduration = 1\n", "run.duration",
         "run.duration: unknown key (expected one of: sample_time_s, duration_s, steady_state_from_s)"),
        ('[controller]\nkind = "pid"\nkp = "x"\n', "controller.kp", "controller.kp: wrong type, expected a number"),
        ("[run]\nsample_time_s = -1\n", "run.sample_time_s",
         "run.sample_time_s = -1: out of range, allowed [1e-6, 1]"),
        ("[run", "toml", "toml: unclosed table, expected `]` (line 1)"),
    ],
)
def test_config_error_has_the_path_and_the_cli_message(text, path, message):
    with pytest.raises(ConfigError) as e:
        piezolab.Experiment.from_toml(text)
    assert isinstance(e.value, ValueError)
    assert e.value.path == path
    assert str(e.value) == message


def test_replace_refusals_name_the_key():
    exp = piezolab.Experiment.default()
    with pytest.raises(ConfigError) as e:
        exp.replace({"controller.kp": -1.0})
    assert e.value.path == "controller.kp" and "out of range" in str(e.value)
    with pytest.raises(ConfigError) as e:
        exp.replace({"controller.lambdaa": 1.0})
    assert e.value.path == "controller.lambdaa" and "unknown key" in str(e.value)
    with pytest.raises(ConfigError) as e:
        exp.replace({"run.duration_s.x": 1.0})
    assert e.value.path == "run.duration_s"
    with pytest.raises(ConfigError) as e:
        exp.replace({"stage.disturbance.3.at_s": 1.0})
    assert e.value.path == "stage.disturbance.3"


def test_config_error_pickles_with_its_path():
    err = pickle.loads(pickle.dumps(ConfigError("controller.kp: bad", "controller.kp")))
    assert err.path == "controller.kp" and str(err) == "controller.kp: bad"


def test_a_panic_in_rust_is_a_python_exception():
    from piezolab import _native

    with pytest.raises(piezolab.InternalError, match="boom"):
        _native._panic_for_test("boom")
    # The interpreter and the module live on.
    assert piezolab.Experiment.default().run(trace=False).samples == 4000


# -- specs ----------------------------------------------------------------------


def test_laws_and_specs_come_from_core():
    kinds = [l["kind"] for l in piezolab.laws()]
    for k in ["pid", "mpc", "pseudo-mpc", "dsmc", "dismc", "ppf-dsmc", "fopid", "dfismc"]:
        assert k in kinds
    pid = piezolab.law("pid")
    names = [p["name"] for p in pid["params"]]
    assert {"kp", "ki", "kd"} <= set(names)
    for p in pid["params"]:
        assert {"name", "unit", "doc", "equation"} <= set(p)
    specs = piezolab.param_specs()
    assert "run" in specs and "stage" in specs and "pid" in specs
    assert {f["name"] for f in specs["run"]} == {"sample_time_s", "duration_s", "steady_state_from_s"}
    assert piezolab.presets() == ["ps1h80", "nominal"]
    assert piezolab.objectives() == ["itae", "rmste", "maxte"]
    with pytest.raises(KeyError):
        piezolab.law("nope")


def test_every_public_name_has_a_docstring():
    for name in piezolab.__all__:
        obj = getattr(piezolab, name)
        if name == "__version__":
            continue
        assert inspect.getdoc(obj), name
        if inspect.isclass(obj):
            for attr, member in vars(obj).items():
                # Slots are data attributes, documented in the class's docstring.
                if attr.startswith("_") or isinstance(member, types.MemberDescriptorType):
                    continue
                target = member.fget if isinstance(member, property) else getattr(member, "__func__", member)
                assert inspect.getdoc(target), f"{name}.{attr}"


def test_the_stubs_declare_every_public_name_and_member():
    import ast
    from pathlib import Path

    tree = ast.parse((Path(piezolab.__file__).parent / "__init__.pyi").read_text())
    declared = {}
    for node in tree.body:
        if isinstance(node, ast.ClassDef):
            declared[node.name] = {
                n.target.id if isinstance(n, ast.AnnAssign) else n.name
                for n in node.body
                if isinstance(n, (ast.FunctionDef, ast.AnnAssign))
            }
        elif isinstance(node, ast.FunctionDef):
            declared[node.name] = set()
        elif isinstance(node, ast.AnnAssign):
            declared[node.target.id] = set()
    for name in piezolab.__all__:
        assert name in declared, name
        obj = getattr(piezolab, name)
        if inspect.isclass(obj) and not issubclass(obj, BaseException):
            public = {a for a in dir(obj) if not a.startswith("_")} - set(dir(tuple))
            assert public <= declared[name], f"{name}: {public - declared[name]} not in the stub"


# -- identification and analysis -------------------------------------------------


def test_identify_simulated_and_from_the_same_data():
    sim = piezolab.identify("nominal", order=(2, 2), duration_s=2.0, seed=2)
    assert sim.report["source"] == "sim:nominal" and sim.report["order"] == [2, 2]
    assert sim.fit_pct > 90 and sim.stable
    assert sim.u.shape == sim.y.shape == sim.y_model.shape
    again = piezolab.identify(u=sim.u, y=sim.y, ts=sim.model.ts, order=(2, 2))
    assert again.model.a == sim.model.a and again.model.b == sim.model.b
    assert again.report["source"] == "arrays"
    with pytest.raises(ConfigError):
        piezolab.identify(u=sim.u, y=sim.y[:-1], ts=sim.model.ts)


def test_identified_model_to_control():
    import control  # the test extras install it

    ident = piezolab.identify(piezolab.Experiment.default(), duration_s=2.0)
    tf = ident.to_control()
    assert isinstance(tf, control.TransferFunction)
    assert tf.dt == ident.model.ts
    assert np.isclose(control.dcgain(tf), ident.report["static_gain_um_per_v"], rtol=1e-9)
    assert np.allclose(sorted(np.abs(tf.poles())), sorted(np.abs(ident.poles)))


def test_analyze_gives_arrays_and_the_plant():
    a = piezolab.analyze(piezolab.Experiment.default(), points=50)
    assert a.linear and a.stable is True
    f = a.frequency
    assert f["hz"].shape == (50,) and f["wc_db"].shape == (50,) and f["wpout_deg"].shape == (50,)
    assert np.all(np.diff(f["hz"]) > 0)
    assert a.closed_loop_poles is not None and np.all(np.abs(a.closed_loop_poles) < 1)
    import control  # the test extras install it

    ts = a.report["sample_time_s"]
    assert a.plant.dt == ts
    assert np.allclose(sorted(np.abs(a.plant.poles())), sorted(np.abs(a.plant_poles)))
    # The closed loop's transfer functions answer core's frequency responses.
    z = np.exp(2j * np.pi * f["hz"] * ts)
    for name in ("wc", "wpin", "wpout"):
        w = a.transfer_function(name)
        assert isinstance(w, control.TransferFunction) and w.dt == ts
        db = 20 * np.log10(np.abs(w(z)))
        assert np.allclose(db, f[f"{name}_db"], atol=1e-6), name
    assert np.allclose(sorted(np.abs(a.transfer_function("wc").poles())), sorted(np.abs(a.closed_loop_poles)))


def test_analyze_a_nonlinear_law():
    a = piezolab.analyze(piezolab.Experiment.default().replace({"controller": {"kind": "ppf-dsmc"}}))
    assert not a.linear and any("nonlinear" in n for n in a.notes)
    assert a.report["ppf_dsmc"] is not None
    assert a.frequency is None and a.transfer_function() is None and a.stable is None


# -- tuning -------------------------------------------------------------------------


def test_tune_threads_give_the_sequential_result():
    exp = piezolab.Experiment.from_toml(SHORT_NOMINAL)
    one = piezolab.tune(exp, population=4, iterations=3, seed=7, threads=1)
    two = piezolab.tune(exp, population=4, iterations=3, seed=7, threads=2)
    assert one.report == two.report and one.experiment == two.experiment
    h = one.history
    assert len(h) == 4 and np.all(np.diff(h) <= 0) and h[-1] == one.best_cost
    ctl = one.experiment.to_dict()["controller"]
    for k, v in one.best.items():
        assert ctl[k] == v
    assert one.experiment.run(trace=False).metrics["itae"] == one.best_cost


def test_tune_progress_and_stop():
    exp = piezolab.Experiment.from_toml(SHORT_NOMINAL)
    seen = []
    full = piezolab.tune(exp, population=4, iterations=3, seed=2, threads=1, progress=seen.append)
    assert [p["iteration"] for p in seen] == [0, 1, 2, 3]
    assert [p["best_cost"] for p in seen] == list(full.history)
    stopped = piezolab.tune(exp, population=4, iterations=3, seed=2, threads=1,
                            progress=lambda p: p["iteration"] < 1)
    assert stopped.report["pso"]["stopped"] and len(stopped.history) == 2
    assert list(stopped.history) == list(full.history[:2])

    def boom(p):
        raise KeyError("from the callback")

    with pytest.raises(KeyError, match="from the callback"):
        piezolab.tune(exp, population=4, iterations=3, seed=2, threads=1, progress=boom)


def test_tune_refusals():
    exp = piezolab.Experiment.from_toml(SHORT_NOMINAL)
    with pytest.raises(ConfigError) as e:
        piezolab.tune(exp, objective="fastest")
    assert e.value.path == "objective"
    with pytest.raises(ConfigError) as e:
        piezolab.tune(exp, ranges={"nope": (0, 1)})
    assert "nope" in str(e.value)


# -- the GIL ---------------------------------------------------------------------------


def test_the_gil_is_released_while_a_run_computes():
    """A long run on a thread; meanwhile this thread counts in pure Python.
    Were the GIL held during the run, the counting would stall for the
    whole run (its longest gap ≈ the run's time); released, it goes on.
    The run is made longer until it lasts at least 0.3 s on this machine."""
    base = piezolab.Experiment.default()
    for duration in (1000.0, 4000.0, 16000.0, 32000.0):
        long = base.replace({"run.duration_s": duration})
        span = {}

        def work():
            span["start"] = time.perf_counter()
            long.run(trace=False)
            span["end"] = time.perf_counter()

        t = threading.Thread(target=work)
        stamps = []
        t.start()
        while t.is_alive():
            stamps.append(time.perf_counter())
        t.join()
        run_s = span["end"] - span["start"]
        if run_s >= 0.3:
            break
    assert run_s >= 0.3, f"the longest run took {run_s:.3f} s: too short to tell"
    inside = [s for s in stamps if span["start"] <= s <= span["end"]]
    gaps = np.diff([span["start"]] + inside + [span["end"]])
    assert gaps.max() < 0.5 * run_s, f"the counting stalled {gaps.max():.3f} s of a {run_s:.3f} s run"


def test_from_file_reads_a_reference_csv_beside_the_file(tmp_path):
    (tmp_path / "steps.csv").write_text("y_d_um\n1.0\n2.5\n4.0\n")
    body = '[run]\nduration_s = 0.01\nsteady_state_from_s = 0.0\n[reference]\nkind = "samples"\n'
    (tmp_path / "exp.toml").write_text(body + 'file = "steps.csv"\n')
    exp = piezolab.Experiment.from_file(tmp_path / "exp.toml")
    ref = exp.to_dict()["reference"]
    assert ref["values_um"] == [1.0, 2.5, 4.0] and "file" not in ref
    inline = piezolab.Experiment.from_toml(body + "values_um = [1.0, 2.5, 4.0]\n")
    assert exp.run(trace=False).digest == inline.run(trace=False).digest
    (tmp_path / "bad.toml").write_text(body + 'file = "missing.csv"\n')
    with pytest.raises(ConfigError) as e:
        piezolab.Experiment.from_file(tmp_path / "bad.toml")
    assert e.value.path == "reference.file" and "missing.csv" in str(e.value)
    (tmp_path / "both.toml").write_text(body + 'file = "steps.csv"\nvalues_um = [1.0]\n')
    with pytest.raises(ConfigError) as e:
        piezolab.Experiment.from_file(tmp_path / "both.toml")
    assert e.value.path == "reference.file" and "together" in str(e.value)
