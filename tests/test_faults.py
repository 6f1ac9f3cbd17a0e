"""Faults that once gave wrong numbers silently: each now ends in a named error or in the correct result.

Items 1-4 of the "no silent wrong results" issue, each compared against a run alone with the same physics.
"""

import mujoco
import numpy as np
import pytest

from flapsim import robofly
from flapsim.cli import main
from flapsim.coupling import Aerodynamics, SimulationDivergedError
from flapsim.paths import model_path

ROBOFLY = str(model_path("robofly/robofly.xml"))


def _robofly(timestep=None):
    m = mujoco.MjModel.from_xml_path(ROBOFLY)
    if timestep is not None:
        m.opt.timestep = timestep
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("start").id)
    return m, d


def _fly(aero, m, d, n, drive=None, extra_forward=False):
    """n steps with the servos on the Robofly pattern; the wing's z force per step."""
    drive = drive or robofly.servos(m)
    pat = robofly.pattern()
    out = np.empty(n)
    for i in range(n):
        drive.apply(d, pat(d.time))
        aero.step(d)
        if extra_forward:
            mujoco.mj_forward(m, d)
        out[i] = d.xfrc_applied[m.body("wing").id, 2]
    return out


# -- 1. a diverging run -------------------------------------------------------------------------------------
def test_muJoCos_auto_reset_is_an_error_not_a_user_reset():
    m, d = _robofly(timestep=0.1)
    aero = Aerodynamics(m)
    with pytest.raises(SimulationDivergedError, match="bad acceleration"):
        _fly(aero, m, d, 400)
    assert d.time < 400 * 0.1  # it did restart (MuJoCo's reset), and flapsim stopped at the first


def test_a_user_reset_still_resets_the_wake():
    m, d = _robofly()
    aero = Aerodynamics(m)
    a = _fly(aero, m, d, 300)
    mujoco.mj_resetDataKeyframe(m, d, m.key("start").id)
    b = _fly(aero, m, d, 300)
    np.testing.assert_array_equal(a, b)


@pytest.mark.filterwarnings("ignore:flapsim.*steps per wingbeat:RuntimeWarning")  # the run is diverging anyway
@pytest.mark.parametrize("timestep", ["0.1", "0.05"])
def test_robofly_cli_exits_non_zero_on_divergence_and_prints_no_figures(timestep, tmp_path, capsys):
    assert main(["robofly", "--timestep", timestep, "--cycles", "4", "--out", str(tmp_path)]) == 1
    cap = capsys.readouterr()
    assert "DivergedError" in cap.err and "lift N" not in cap.out


# -- 2. one model, two MjData ---------------------------------------------------------------------------------
def test_one_binding_refuses_a_second_mjdata():
    m, d1 = _robofly()
    d2 = mujoco.MjData(m)
    aero = Aerodynamics(m)
    aero.step(d1)
    with pytest.raises(RuntimeError, match="one Aerodynamics per MjData"):
        aero.step(d2)


def test_two_bindings_of_one_model_fly_two_mjdata_as_if_alone():
    alone_m, alone_d = _robofly()
    alone = _fly(Aerodynamics(alone_m), alone_m, alone_d, 400)
    m, d1 = _robofly()
    d2 = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d2, m.key("start").id)
    a1 = Aerodynamics(m)
    a2 = Aerodynamics(m)  # formerly: "fluid density is 0" (the first binding had zeroed it)
    assert a2.rho == a1.rho == 880.0
    np.testing.assert_array_equal(m.dof_armature, alone_m.dof_armature)  # the stabiliser's armature once
    m.opt.density = 880.0  # the user restores the density: a third binding adds no armature either
    Aerodynamics(m)
    np.testing.assert_array_equal(m.dof_armature, alone_m.dof_armature)
    assert m.opt.density == 0.0
    drive = robofly.servos(m)
    pat = robofly.pattern()
    f1, f2 = np.empty(400), np.empty(400)
    body = m.body("wing").id
    for i in range(400):  # interleaved, step by step
        for a, d, f in ((a1, d1, f1), (a2, d2, f2)):
            drive.apply(d, pat(d.time))
            a.step(d)
            f[i] = d.xfrc_applied[body, 2]
    np.testing.assert_array_equal(f1, alone)
    np.testing.assert_array_equal(f2, alone)


# -- 3. an extra mj_forward ---------------------------------------------------------------------------------
@pytest.mark.parametrize("integrator", ["EULER", "IMPLICITFAST"])
def test_an_extra_mj_forward_after_each_step_changes_nothing(integrator):
    runs = []
    for extra in (False, True):
        m, d = _robofly()
        m.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator}")
        runs.append((_fly(Aerodynamics(m), m, d, 600, extra_forward=extra), d.qpos.copy()))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])


# -- 4. integrator or timestep changed after binding ---------------------------------------------------------
def test_a_timestep_changed_after_binding_is_what_a_fresh_binding_gives():
    m, d = _robofly()
    aero = Aerodynamics(m)  # bound at 6 ms
    m.opt.timestep = 0.003
    changed = _fly(aero, m, d, 500)
    fresh_m, fresh_d = _robofly(timestep=0.003)
    fresh = _fly(Aerodynamics(fresh_m), fresh_m, fresh_d, 500)
    np.testing.assert_allclose(changed, fresh, rtol=0, atol=1e-12 * np.abs(fresh).max())
    assert aero.wings[0].state.steps == 500


def test_rk4_switched_on_after_binding_advances_the_wake_once_per_step():
    m, d = _robofly()
    aero = Aerodynamics(m)
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    with aero.installed(d):
        drive, pat = robofly.servos(m), robofly.pattern()
        for _ in range(200):
            drive.apply(d, pat(d.time))
            mujoco.mj_step(m, d)
    assert aero.wings[0].state.steps == 200


# -- 5. wing geometry checked across the chord and the joints' roles -----------------------------------------
def _wing_model(decl: str, axes=("0 0 1", "0 -1 0")) -> str:
    """A rectangle wing 0.1 m long, 0.02 m chord (the box geom lies from x = -0.02 to 0, LE at x = 0)."""
    return f"""<mujoco><option density="1.2"/>
      <custom><text name="flapsim.wing.w" data="{decl}"/></custom>
      <worldbody><body name="root"><joint name="stroke" type="hinge" axis="{axes[0]}"/>
        <geom type="sphere" size="0.005" mass="0.001"/>
        <body name="wing"><joint name="pitch" type="hinge" axis="{axes[1]}"/>
          <geom type="box" size="0.01 0.05 0.0005" pos="-0.01 0.05 0" mass="0.0001"/></body></body></worldbody>
    </mujoco>"""


BASE = "body=wing; stroke=stroke; pitch=pitch; planform=rectangle; R=0.1; chord=0.02; a=-1; chord_axis=-1 0 0; span=0 1 0"


def test_a_well_declared_wing_binds():
    Aerodynamics(mujoco.MjModel.from_xml_string(_wing_model(BASE)))


@pytest.mark.parametrize("change, words", [
    (("chord=0.02", "chord=20"), "larger than the geoms"),  # millimetres read as metres
    (("chord=0.02", "chord=0.2"), "larger than the geoms"),  # a planform far larger than the geom
    (("chord_axis=-1 0 0", "chord_axis=1 0 0"), "flip it"),
    (("pitch=pitch", "pitch=stroke"), "named both"),
    (("planform=rectangle", "strips=1000000000000; planform=rectangle"), "strips must be an integer from 1 to"),
    (("planform=rectangle", "strips=\u00b2; planform=rectangle"), "strips must be an integer from 1 to"),  # a digit
    # to str.isdigit, not to int(): it was a bare ValueError
])
def test_bad_wing_geometry_is_a_named_error(change, words):
    from flapsim.coupling import DeclarationError

    with pytest.raises(DeclarationError, match=words) as exc:
        Aerodynamics(mujoco.MjModel.from_xml_string(_wing_model(BASE.replace(*change))))
    assert "flapsim.wing.w" in str(exc.value)


def test_swapped_stroke_and_pitch_joints_are_a_named_error():
    from flapsim.coupling import DeclarationError

    swapped = BASE.replace("stroke=stroke; pitch=pitch", "stroke=pitch; pitch=stroke")
    with pytest.raises(DeclarationError, match="swapped"):
        Aerodynamics(mujoco.MjModel.from_xml_string(_wing_model(swapped)))


# -- 6. flapsim tune keeps a finished search ------------------------------------------------------------------
def _fake_result():
    return {"kind": "cascaded", "cases": ["tilt:0"], "before": {"cost": 2.0}, "best": {"cost": 1.0,
            "gains": {"position_hz": 0.7, "attitude_hz": 3.0}}}


def test_tuned_scenario_text_is_escaped_and_reads_back(tmp_path):
    import tomllib

    from flapsim import scenario, tune

    base = tmp_path / "base.toml"
    base.write_text('name = "b"\ndescription = "two\\nlines \\"quoted\\" \\\\ back"\n[start]\nposition_m = [0.0, 0.0, 0.3]\n')
    out = tune.write_scenario(tmp_path / "t.toml", str(base), _fake_result())
    data = tomllib.loads(out.read_text())
    assert data["description"].startswith('two\nlines "quoted" \\ back')
    assert scenario.load(out).gains["attitude_hz"] == 3.0
    assert not list(tmp_path.glob(".t.toml.*"))  # no temporary file left


@pytest.mark.parametrize("argv, words", [
    (["--start", "position_hz=-1"], "finite number > 0"),
    (["--start", "position_hz=nan"], "finite number > 0"),
    (["--effort-weight", "nan"], "--effort-weight"),
    (["--seconds", "inf"], "--seconds"),
])
def test_tune_rejects_non_finite_gains_and_weights_before_any_rollout(argv, words, capsys):
    assert main(["tune", "--cases", "tilt:0", *argv]) == 2
    assert words in capsys.readouterr().err


def test_tune_checks_out_before_the_search(tmp_path, capsys):
    (tmp_path / "exists.toml").write_text("name = 'x'\n")
    (tmp_path / "afile").write_text("")
    for out, words in ((tmp_path / "exists.toml", "give --force"), (tmp_path / "afile" / "t.toml", "not a folder"),
                       (tmp_path, "is a folder")):
        assert main(["tune", "--cases", "tilt:0", "--out", str(out)]) == 2
        assert words in capsys.readouterr().err, out


def test_tune_prints_the_result_even_if_writing_fails(tmp_path, monkeypatch, capsys):
    import json

    from flapsim import tune

    monkeypatch.setattr(tune, "tune", lambda *a, **k: {**_fake_result(), "seconds": 1.0, "generations": 1,
                                                         "population": 1, "backend": "local", "wall_s": 0.1})

    def broken(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(tune, "write_scenario", broken)
    assert main(["tune", "--cases", "tilt:0", "--out", str(tmp_path / "t.toml"), "--json"]) == 1
    cap = capsys.readouterr()
    r = json.loads(cap.out)
    assert r["best"]["gains"]["attitude_hz"] == 3.0 and "disk full" in r["write_error"]
    assert "could not write" in cap.err


def test_tune_without_out_writes_no_file_and_says_how_to_save(tmp_path, monkeypatch, capsys):
    """Without --out nothing is written (it overwrote out/tuned.toml), and the summary says how to keep it."""
    from flapsim import tune

    monkeypatch.setattr(tune, "tune", lambda *a, **k: {**_fake_result(), "seconds": 1.0, "generations": 1,
                                                         "population": 1, "backend": "local", "wall_s": 0.1})
    written = []
    monkeypatch.setattr(tune, "write_scenario", lambda *a, **k: written.append(a))
    monkeypatch.chdir(tmp_path)
    assert main(["tune", "--cases", "tilt:0"]) == 0
    assert not written and not any(tmp_path.rglob("*.toml")) and "--out" in capsys.readouterr().out


# -- 7. tracebacks turned into one-line errors ---------------------------------------------------------------
def test_binary_and_non_utf8_scenario_files_are_named_errors(tmp_path, capsys):
    (tmp_path / "bin.toml").write_bytes(b"name = \"x\"\x00\x01")
    (tmp_path / "latin.toml").write_bytes("description = 'caf\xe9'".encode("latin-1"))
    for f, words in (("bin.toml", "binary"), ("latin.toml", "UTF-8")):
        assert main(["hover", str(tmp_path / f)]) == 2
        assert words in capsys.readouterr().err


def test_a_folder_named_like_a_built_in_scenario_does_not_shadow_it(tmp_path, monkeypatch):
    from flapsim import scenario

    monkeypatch.chdir(tmp_path)
    (tmp_path / "hover").mkdir()
    assert scenario.load("hover").name == "hover"


def test_hover_json_has_null_not_nan_for_an_empty_window(capsys):
    import json

    assert main(["hover", "hover", "--seconds", "0.3", "--json"]) == 0
    text = capsys.readouterr().out
    assert "NaN" not in text and json.loads(text)["position_rms_m"] is None


def test_an_open_loop_run_shorter_than_its_feedback_says_there_is_no_growth_to_measure(capsys):
    """open_loop freezes the command after 1 s: a 0.3 s run has no open-loop stretch (it was an IndexError)."""
    import json

    assert main(["hover", "open_loop", "--seconds", "0.3", "--json"]) == 0
    g = json.loads(capsys.readouterr().out)["open_loop_growth"]
    assert g["doubling_s"] is None and "after the feedback stopped at 1 s" in g["why"]


# -- install anywhere: the wheel carries the models and scenarios ---------------------------------------------
@pytest.mark.slow
def test_a_non_editable_install_runs_the_commands_from_anywhere(tmp_path):
    """pip install . (not editable) into a prefix of its own: run from a folder outside the checkout, that
    install's flapsim finds its models and scenarios (share/flapsim) and flies robofly and hover."""
    import json
    import os
    import subprocess
    import sys
    import sysconfig
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    prefix = tmp_path / "prefix"
    # (--ignore-installed: without it pip uninstalls the environment's own flapsim, the editable install, first)
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--ignore-installed", "-q", "--prefix",
                    str(prefix), str(root)],
                   check=True, capture_output=True, timeout=600)
    purelib = sysconfig.get_path("purelib", vars={"base": str(prefix), "platbase": str(prefix)})
    env = {**os.environ, "PYTHONPATH": purelib}
    away = tmp_path / "elsewhere"
    away.mkdir()

    def flapsim(*argv):
        r = subprocess.run([sys.executable, *argv], capture_output=True, text=True, timeout=600, cwd=away, env=env)
        assert r.returncode == 0, r.stderr[-2000:]
        return r.stdout

    where = flapsim("-c", "import flapsim, flapsim.paths as p; print(flapsim.__file__); print(p.DATA_ROOT)").split()
    assert Path(where[0]).is_relative_to(prefix) and Path(where[1]) == prefix / "share" / "flapsim", where
    assert json.loads(flapsim("-m", "flapsim", "robofly", "--cycles", "1", "--json", "--out", "out"))["stages"]
    assert json.loads(flapsim("-m", "flapsim", "hover", "--seconds", "0.2", "--json"))["variant"] == "robot"
    # and the environment's own flapsim is still there (the other tests' subprocesses import it)
    mine = subprocess.run([sys.executable, "-c", "import flapsim; print(flapsim.__file__)"], capture_output=True,
                          text=True, timeout=120, cwd=away)
    assert mine.returncode == 0 and not Path(mine.stdout.strip()).is_relative_to(prefix), mine.stderr[-500:]


@pytest.mark.slow
def test_the_wheel_carries_every_model_and_scenario(tmp_path):
    import subprocess
    import sys
    import zipfile
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w",
                    str(tmp_path), str(root)], check=True, capture_output=True)
    (wheel,) = tmp_path.glob("flapsim-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    shipped = {n.split("/share/flapsim/", 1)[1] for n in names if "/share/flapsim/" in n}
    wanted = {str(p.relative_to(root)) for p in (root / "models").rglob("*.xml")} | \
             {str(p.relative_to(root)) for p in (root / "scenarios").glob("*.toml")}
    assert wanted <= shipped, wanted - shipped


def test_installed_data_is_found_when_there_is_no_source_tree(tmp_path, monkeypatch):
    import sysconfig

    from flapsim import paths

    share = tmp_path / "prefix" / "share" / "flapsim"
    (share / "models" / "mjcf").mkdir(parents=True)
    (share / "scenarios").mkdir()
    monkeypatch.setattr(sysconfig, "get_paths", lambda *a, **k: {"data": str(tmp_path / "prefix")})
    assert paths.data_root(source=tmp_path / "no_checkout") == share


@pytest.mark.parametrize("scene, camera", [("robofly/scene.xml", "side"), ("hummingbird/scene_robot.xml", "track"),
                                           ("hummingbird/scene.xml", "track"), ("hummingbird/scene_passive.xml", "track")])
def test_every_model_has_a_camera(scene, camera):
    m = mujoco.MjModel.from_xml_path(str(model_path(scene)))
    assert m.camera(camera).id >= 0


@pytest.mark.parametrize("argv, words", [
    (["robofly", "--cycles", "1e9"], "GiB for the traces"),
    (["robofly", "--cycles", "4", "--timestep", "1e-9"], "GiB for the traces"),
    (["robofly", "--rrd", "."], "is a folder"),
    (["hover", "--rrd", "/proc/version/x.rrd"], "not a folder"),
])
def test_impossible_requests_are_refused_before_any_work(argv, words, capsys):
    assert main(argv) == 2
    assert words in capsys.readouterr().err


def test_infinite_timestep_is_refused(capsys):
    with pytest.raises(SystemExit):
        main(["robofly", "--timestep", "inf"])
    assert "finite positive" in capsys.readouterr().err


@pytest.mark.parametrize("components", [[], ["added_mass_dirichlet", "added_mass_kutta"]])
def test_a_scenario_without_lift_is_refused_at_load(components, tmp_path):
    from flapsim import scenario

    f = tmp_path / "nolift.toml"
    f.write_text(f"name = 'n'\n[aero]\ncomponents = {components!r}\n".replace("'", '"'))
    with pytest.raises(scenario.ScenarioError, match="no component that produces lift"):
        scenario.load(f)


@pytest.mark.slow
@pytest.mark.parametrize("signame", ["SIGTERM", "SIGINT"])  # (SIGINT printed a traceback through numba frames)
def test_sigterm_closes_the_recording_and_prints_one_line(tmp_path, signame):
    import os
    import signal
    import subprocess
    import sys
    import time

    rrd = tmp_path / "cut.rrd"
    env = {**os.environ, "HOME": str(tmp_path)}
    proc = subprocess.Popen([sys.executable, "-m", "flapsim", "hover", "--seconds", "600", "--rrd", str(rrd)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.time() + 120
    while time.time() < deadline and not (rrd.exists() and rrd.stat().st_size > 100_000):
        time.sleep(0.5)
    proc.send_signal(getattr(signal, signame))
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert "interrupted" in err and "Traceback" not in err
    ok = subprocess.run(["rerun", "rrd", "verify", str(rrd)], capture_output=True, text=True, env=env, timeout=120)
    assert ok.returncode == 0, ok.stdout + ok.stderr


# -- a battery of command-line and scenario-file faults: each a named one-line error, exit 2, before any work ----
_BAD_SCENARIOS = {
    "unknown_key.toml": ('name = "x"\nbogus_key = 3\n', "unknown key(s) ['bogus_key']"),
    "seconds_text.toml": ('name = "x"\nseconds = "six"\n', "seconds must be a number"),
    "gust_two.toml": ('name = "x"\n[wind]\ngust_m_s = [1.0, 2.0]\n', "wind.gust_m_s must be a list of three"),
    "controller.toml": ('name = "x"\ncontroller_kind = "pid"\n', "controller_kind must be one of"),
    "sensors.toml": ('name = "x"\n[sensors]\nkind = "lidar"\n', "sensors.kind must be"),
    "nan_start.toml": ('name = "x"\n[start]\nposition_m = [0.0, 0.0, nan]\n', "start.position_m values must lie"),
}


@pytest.mark.parametrize("argv, says", [
    (["hover", "--seconds", "-1"], "--seconds must lie in (0, 600]"),
    (["hover", "--seconds", "nan"], "--seconds must lie in (0, 600]"),
    (["hover", "--seconds", "1000"], "--seconds must lie in (0, 600]"),
    (["hover", "no_such_scenario"], "no scenario file"),
    (["hover", "--variant", "bogus"], "invalid choice: 'bogus'"),
    (["hover", "--video", "out.avi"], "ending in .mp4"),
    (["hover", "--video", "{tmp}/v.mp4", "--video-slowdown", "0"], "--video-slowdown must be a positive number"),
    (["view", "--slowdown", "-1"], "--slowdown must be a positive number"),
    (["robofly", "--cycles", "0"], "--cycles must be a number >= 1"),
    (["robofly", "--cycles", "0.9"], "--cycles must be a number >= 1"),  # (was an IndexError after every stage)
    (["hover", "--seconds", "0.1", "--rrd", "/proc/flapsim.rrd"], "cannot hold new files"),  # (root passes os.access)
    (["robofly", "--out", "/proc/flapsim"], "cannot hold new files"),
    (["robofly", "--timestep", "0"], "--timestep must be a finite positive number"),
    (["modes", "--beats", "0"], "--beats must be an integer >= 1"),
    (["bench", "--repeats", "0"], "--repeats must be >= 1"),
] + [(["hover", "{tmp}/" + name], says) for name, (_, says) in _BAD_SCENARIOS.items()])
def test_cli_and_scenario_faults_are_named_errors_before_any_work(tmp_path, argv, says):
    import subprocess
    import sys

    for name, (text, _) in _BAD_SCENARIOS.items():
        (tmp_path / name).write_text(text)
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    r = subprocess.run([sys.executable, "-m", "flapsim", *argv], capture_output=True, text=True, timeout=120,
                       cwd=tmp_path)
    assert r.returncode == 2, (r.returncode, r.stderr[-500:])
    assert says in r.stderr and "Traceback" not in r.stderr
    assert "trim:" not in r.stderr and not r.stdout.strip()  # nothing flown, no figures printed


def test_the_compile_notice_shows_with_an_empty_numba_cache_dir(tmp_path):
    """With NUMBA_CACHE_DIR set to an empty folder the kernels will compile: the user is told, not left waiting."""
    import os
    import subprocess
    import sys

    code = ("import mujoco; from flapsim.coupling import Aerodynamics; from flapsim.paths import model_path; "
            "Aerodynamics(mujoco.MjModel.from_xml_path(str(model_path('robofly/robofly.xml'))))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                       env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)})
    assert r.returncode == 0, r.stderr[-1000:]
    assert "compiling the aerodynamics kernels" in r.stderr and str(tmp_path) in r.stderr


def test_a_copy_of_a_bound_model_is_refused_with_a_message_that_says_why():
    """Binding moves the density into flapsim (MuJoCo's own fluid forces off): a deepcopy of the bound model has
    density 0.  Its error must say so, not only ask for a density (issue 14, item 2)."""
    import copy

    from flapsim.coupling import DeclarationError

    m = mujoco.MjModel.from_xml_path(str(model_path("robofly/robofly.xml")))
    Aerodynamics(m)
    with pytest.raises(DeclarationError, match="copy of a model that flapsim has bound"):
        Aerodynamics(copy.deepcopy(m))
    Aerodynamics(m)  # the original binds again


@pytest.mark.parametrize("timestep, driven, count, bound_at", [(0.035, True, 170, None), (0.025, True, None, None),
                                                              (0.035, False, None, None), (0.035, True, 170, 0.006)])
def test_the_resolution_warning_counts_the_wingbeat_once_and_not_for_a_wing_held_still(timestep, driven, count,
                                                                                      bound_at):
    """Robofly's 5.95 s wingbeat: at 0.035 s, 170 steps (fewer than 200: one warning, with that count); at
    0.025 s, 238 (none); a wing held still by its servos at the keyframe makes no wingbeat (none); bound at
    6 ms and then flown at 35 ms (item 4: as the viewer lets a user do), the warning counts the steps flown."""
    import warnings

    m = mujoco.MjModel.from_xml_path(str(model_path("robofly/robofly.xml")))
    m.opt.timestep = bound_at or timestep
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    pat, drive = robofly.pattern(), robofly.servos(m)
    aero = Aerodynamics(m)
    m.opt.timestep = timestep
    held = {key: (float(d.qpos[m.jnt_qposadr[m.joint(joint).id]]), 0.0, 0.0) for joint, key in robofly.JOINTS.items()}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for _ in range(int(6 / robofly.FREQUENCY_HZ / timestep)):
            drive.apply(d, pat(d.time) if driven else held)
            aero.step(d)
    said = [str(w.message) for w in caught if "steps per wingbeat" in str(w.message)]
    assert said == ([] if count is None else [said[0]]) and (count is None or f"{count} steps per" in said[0]), said


@pytest.mark.slow
def test_an_interrupted_robofly_keeps_the_finished_stages_traces_and_prints_one_line(tmp_path):
    import os
    import signal
    import subprocess
    import sys

    env = {**os.environ, "HOME": str(tmp_path)}
    proc = subprocess.Popen([sys.executable, "-m", "flapsim", "robofly", "--cycles", "8", "--timestep", "0.0005",
                             "--out", str(tmp_path)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env)
    for line in proc.stderr:  # the progress lines: once the second stage has started, the first is finished
        if "stage 2/" in line:
            break
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    said = [ln for ln in err.splitlines() if ln.startswith("flapsim")]
    assert len(said) == 1 and "interrupted in stage 2 of" in said[0] and "Traceback" not in err, err
    traces = np.load(tmp_path / "robofly_traces.npz")
    assert any(k.endswith("__lift") for k in traces.files) and not out.strip()


@pytest.mark.parametrize("command", ["robofly", "hover", "modes", "tune", "bench", "view"])
def test_every_command_help_shows_its_defaults_and_an_example(command, capsys):
    """--help shows every default (a default of 0 too: it was hidden as if it were False) and an example."""
    import re

    with pytest.raises(SystemExit):
        main([command, "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "example" in text
    if command == "tune":
        assert re.search(r"--seed SEED seed of the search \(default: 0\)", text)
        assert re.search(r"--generations GENERATIONS generations of the cross-entropy search \(default: 4\)", text)
