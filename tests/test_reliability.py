"""Reliability and security of a run's folder (issue 12): data checkpoints (no pickle), hashes, planted and swapped
files, links, name collisions, changed records, a second run into one folder, file modes."""

from __future__ import annotations

import json
import os
import pickle
import shutil
import textwrap
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from hsiloop.cli import main
from hsiloop.errors import HsiloopError
from hsiloop.io.checkpoint import decode, encode, read_checkpoint, write_checkpoint
from hsiloop.io.lock import folder_lock
from hsiloop.study import load_study, parse_study, prepare
from hsiloop.study.pipeline import stage_fingerprints
from hsiloop.study.schema import file_name

TINY = """
[study]
name = "tiny"
seed = 3
[data]
{data}
[frf]
force_window_s = 0.2
selection = {{ method = "peak", n_points = 25 }}
[frf.overrides.empty]
exponential_tau_s = 1.0
[structure]
model = "SDOF"
priors = "table_3_1"
[models.PI]
occupant = "PI"
condition = "occupied"
priors = "table_4_3"
[models.PD]
occupant = "PD"
condition = "occupied"
priors = "table_4_3"
[sampler]
n_tmcmc = 200
n_chains = 4
n_iterations = 400
burn_in = 200
max_iterations = 400
n_predictive = 200
[evidence]
methods = ["vegas"]
neval = {neval}
n_repeats = 2
"""

LAB = 'virtual_lab = { configuration = "A", seed = 2 }'


def _study(folder: Path, *, data: str = LAB, neval: int = 1000, name: str = "tiny.toml") -> Path:
    path = folder / name
    path.write_text(textwrap.dedent(TINY.format(data=data, neval=neval)))
    return path


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A 13-second study (PI calibrates, PD's fit fails) run once; its folder is copied by each test."""
    folder = tmp_path_factory.mktemp("tiny")
    study = _study(folder)
    out = folder / "out"
    assert main(["run", str(study), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    return study, out


def _copy(tiny_run, tmp_path) -> tuple[Path, Path]:
    study, out = tiny_run
    target = tmp_path / "out"
    shutil.copytree(out, target, symlinks=True)
    return study, target


def _resume(study: Path, out: Path, capsys) -> tuple[int, str]:
    capsys.readouterr()
    code = main(["run", str(study), "--out", str(out), "--quiet", "--workers", "1", "--resume"])
    return code, capsys.readouterr().err


CHECKPOINTS = Path(".hsiloop") / "checkpoints" / "tiny"


@dataclass(frozen=True)
class _Leaf:
    name: str
    values: np.ndarray
    flags: tuple


def test_the_codec_round_trips_data_and_builds_only_registered_types():
    value = {
        "a": (_Leaf("x", np.arange(6.0).reshape(2, 3), (True, None, float("nan"))), [1, 2.5, "s"]),
        10.0: {"inf": float("-inf"), "mask": np.array([True, False])},
        "n": np.int64(3),
    }
    tree, arrays = encode(value)
    json.dumps(tree, allow_nan=False)  # pure JSON: no NaN literals, no code
    back = decode(tree, arrays, {"_Leaf": _Leaf})
    leaf = back["a"][0]
    assert isinstance(leaf, _Leaf) and leaf.flags[:2] == (True, None) and np.isnan(leaf.flags[2])
    np.testing.assert_array_equal(leaf.values, value["a"][0].values)
    assert back[10.0]["inf"] == float("-inf") and back["n"] == 3 and back["a"][1] == [1, 2.5, "s"]
    with pytest.raises(HsiloopError, match="'_Leaf' is not one a checkpoint may hold"):
        decode(tree, arrays, {})
    with pytest.raises(HsiloopError, match="cannot store a value of type builtin_function"):
        encode({"f": len})
    with pytest.raises(HsiloopError, match="dtype object"):
        encode(np.array([object()]))


def test_a_file_checks_its_hash_and_header(tmp_path):
    path = tmp_path / "c.npz"
    write_checkpoint(path, {"x": np.linspace(0, 1, 50)}, header={"stage": "s", "fingerprint": "f"})
    header, value = read_checkpoint(path, header={"stage": "s"}, registry={})
    assert header["fingerprint"] == "f" and value["x"][-1] == 1.0
    with pytest.raises(HsiloopError, match="another stage"):
        read_checkpoint(path, header={"stage": "t"}, registry={})
    good = path.read_bytes()
    # A bit flipped on disk, at every byte of the file: the deflate stream, the zip's structure, a member's CRC
    # or the content hash catches it (our one error, never another exception), or it fell in a field that
    # does not touch the content (a local header's date) and the value read is the one written.
    caught = 0
    for at in range(len(good)):
        data = bytearray(good)
        data[at] ^= 0x01
        try:
            _, value = read_checkpoint(bytes(data), header={"stage": "s"}, registry={})
        except HsiloopError:
            caught += 1
        else:
            assert np.array_equal(value["x"], np.linspace(0, 1, 50))
    assert caught > len(good) // 2
    # A sample changed and the file rewritten whole (valid zip, valid CRCs): the content hash catches it.
    write_checkpoint(path, {"x": np.linspace(0, 1, 50)}, header={"stage": "s", "fingerprint": "f"})
    with np.load(path) as npz:
        members = {k: npz[k].copy() for k in npz.files}
    key = next(k for k in members if not k.startswith("__"))
    members[key][7] = np.nextafter(members[key][7], 2.0)  # one ulp
    np.savez(path, **members)
    with pytest.raises(HsiloopError, match="damaged checkpoint"):
        read_checkpoint(path, header={"stage": "s"}, registry={})


def test_a_planted_pickle_is_refused_and_never_runs(tiny_run, tmp_path, capsys):
    study, out = _copy(tiny_run, tmp_path)
    marker = tmp_path / "pwned"

    class Payload:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    (out / CHECKPOINTS / "model_PI.npz").write_bytes(pickle.dumps(Payload()))
    code, err = _resume(study, out, capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "not a readable hsiloop checkpoint" in err
    assert not marker.exists()
    # An extra file that is no checkpoint of this study is refused too.
    shutil.copy(tiny_run[1] / CHECKPOINTS / "model_PI.npz", out / CHECKPOINTS / "model_PI.npz")
    (out / CHECKPOINTS / "model_PI.pkl").write_bytes(pickle.dumps(Payload()))
    code, err = _resume(study, out, capsys)
    assert code == 2 and "not a checkpoint of this study" in err and not marker.exists()


def test_a_swapped_or_flipped_checkpoint_is_refused(tiny_run, tmp_path, capsys):
    study, out = _copy(tiny_run, tmp_path)
    folder = out / CHECKPOINTS
    pi, pd = (folder / "model_PI.npz").read_bytes(), (folder / "model_PD.npz").read_bytes()
    (folder / "model_PI.npz").write_bytes(pd)
    (folder / "model_PD.npz").write_bytes(pi)
    code, err = _resume(study, out, capsys)
    assert code == 2 and "another stage" in err and len(err.strip().splitlines()) == 1
    (folder / "model_PD.npz").write_bytes(pd)
    flipped = bytearray(pi)
    flipped[len(flipped) // 2] ^= 0x10
    (folder / "model_PI.npz").write_bytes(bytes(flipped))
    code, err = _resume(study, out, capsys)
    assert code == 2 and ("damaged" in err or "not a readable" in err)


def test_checkpoints_hold_no_pickle_and_files_follow_the_umask(tiny_run):
    _, out = tiny_run
    for path in (out / CHECKPOINTS).iterdir():
        with np.load(path, allow_pickle=False) as npz:  # would raise on an object array
            assert "__tree__" in npz.files and all(npz[k].dtype != object for k in npz.files)
    mask = os.umask(0o022)
    os.umask(mask)
    for path in (
        out / "summary.json",
        out / "report.html",
        out / CHECKPOINTS / "structure.npz",
        out / "tiny" / "posteriors" / "PI.nc",
    ):
        assert path.stat().st_mode & 0o777 == 0o666 & ~mask


def test_a_link_inside_the_output_folder_is_refused_and_its_target_untouched(tiny_run, tmp_path, capsys):
    study, out = _copy(tiny_run, tmp_path)
    victim = tmp_path / "victim"
    (victim / "tiny").mkdir(parents=True)
    (victim / "tiny" / "precious.txt").write_text("keep me")
    shutil.rmtree(out / ".hsiloop" / "checkpoints")
    (out / ".hsiloop" / "checkpoints").symlink_to(victim, target_is_directory=True)
    capsys.readouterr()
    code = main(["run", str(study), "--out", str(out), "--quiet", "--workers", "1"])
    err = capsys.readouterr().err
    assert code == 2 and "symbolic link" in err and len(err.strip().splitlines()) == 1
    assert (victim / "tiny" / "precious.txt").read_text() == "keep me"
    (out / ".hsiloop" / "checkpoints").unlink()
    shutil.rmtree(out / "tiny" / "figures")
    (out / "tiny" / "figures").symlink_to(victim, target_is_directory=True)
    code = main(["run", str(study), "--out", str(out), "--quiet", "--workers", "1"])
    assert code == 2 and "symbolic link" in capsys.readouterr().err
    assert sorted(p.name for p in victim.iterdir()) == ["tiny"]


@pytest.mark.parametrize(
    "names, message",
    [
        (("P I", "P_I"), "would share the file name 'P_I'"),
        (("Müller", "Muller"), "would share the file name 'Muller'"),
        (("structure", "PI"), "the reserved name 'structure'"),
        (("pi", "PI"), "would share the file name"),  # case-insensitive file systems
    ],
)
def test_names_that_would_share_a_file_are_refused(names, message):
    models = "".join(f'[models."{n}"]\noccupant = "PI"\ncondition = "occupied"\npriors = "table_4_3"\n' for n in names)
    text = f'[study]\nname = "x"\nseed = 1\n[data]\n{LAB}\n[structure]\nmodel = "SDOF"\npriors = "table_3_1"\n{models}'
    with pytest.raises(HsiloopError, match=message):
        parse_study(text, "s.toml")


@pytest.mark.parametrize(
    "text, expected",
    [
        ("..", "x"),
        ("../etc", "etc"),
        ("a/b", "a_b"),
        (".hidden", "hidden"),
        ("NUL", "NUL_"),
        ("李", "u674e"),
        ("Müller", "Muller"),
        ("x" * 300, "x" * 80),
    ],
)
def test_file_names_stay_inside_their_folder(text, expected):
    assert file_name(text) == expected


def test_a_study_named_dot_dot_writes_inside_out(tmp_path):
    study = _study(tmp_path)
    study.write_text(study.read_text().replace('name = "tiny"', 'name = ".."'))
    from hsiloop.study.runner import study_folder_name

    assert study_folder_name(load_study(study)) == "study"


def test_stage_fingerprints_follow_what_each_stage_reads(tmp_path):
    base = stage_fingerprints(prepare(load_study(_study(tmp_path))))
    more = stage_fingerprints(prepare(load_study(_study(tmp_path, neval=2000, name="b.toml"))))
    # neval is read by the evidence only: the calibrations stay valid.
    assert all(base[s] == more[s] for s in ("structure", "model/PI", "model/PD"))
    assert all(base[s] != more[s] for s in ("evidence/PI", "evidence/PD"))
    other = stage_fingerprints(
        prepare(load_study(_study(tmp_path, data=LAB.replace("seed = 2", "seed = 4"), name="c.toml")))
    )
    assert all(base[s] != other[s] for s in base)  # other records: everything


def test_a_changed_record_reruns_the_stages_that_read_it(tmp_path, caplog):
    """Record files: after one changes, --resume runs again what reads it and keeps the rest (issue 12, 4)."""
    lab = tmp_path / "lab"
    _study(tmp_path)
    assert main(["simulate", str(tmp_path / "tiny.toml"), "--out", str(lab)]) == 0
    study = lab / "study.toml"  # the same study, reading the records from files
    out = tmp_path / "out"
    assert main(["run", str(study), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    first = json.loads((out / "summary.json").read_text())["studies"]["tiny"]
    records = sorted(lab.glob("occupied_D2*.csv"))
    lines = records[0].read_text().splitlines()
    header, rows = lines[0], lines[1:]
    cols = rows[len(rows) // 2].split(",")
    cols[2] = repr(float(cols[2]) + 0.05)  # one response sample changed
    rows[len(rows) // 2] = ",".join(cols)
    records[0].write_text("\n".join([header, *rows]) + "\n")
    caplog.clear()
    from hsiloop.study import pipeline as pipeline_module

    calls = []
    original = pipeline_module._calibrate_structure
    pipeline_module._calibrate_structure = lambda p: calls.append(1) or original(p)
    try:
        assert main(["-v", "run", str(study), "--out", str(out), "--quiet", "--workers", "1", "--resume"]) == 0
    finally:
        pipeline_module._calibrate_structure = original
    assert calls == []  # the empty structure's records did not change
    assert "model/PI: changed since its checkpoint" in caplog.text
    second = json.loads((out / "summary.json").read_text())["studies"]["tiny"]
    assert second["structure"]["parameters"] == first["structure"]["parameters"]


def test_a_second_run_into_a_locked_folder_exits_2_naming_the_first(tiny_run, tmp_path, capsys):
    study, out = _copy(tiny_run, tmp_path)
    with folder_lock(out / ".hsiloop" / "lock"):
        capsys.readouterr()
        code = main(["run", str(study), "--out", str(out), "--quiet", "--workers", "1"])
        err = capsys.readouterr().err
    assert code == 2 and f"PID {os.getpid()}" in err and len(err.strip().splitlines()) == 1
    # Released: the folder is usable again.
    assert main(["run", str(study), "--out", str(out), "--quiet", "--workers", "1", "--resume"]) == 0


BASE = (
    '[study]\nname = "x"\nseed = 1\n[data]\n' + LAB + '\n[structure]\nmodel = "SDOF"\npriors = "table_3_1"\n'
    '[models.PI]\noccupant = "PI"\ncondition = "occupied"\npriors = "table_4_3"\n'
)


@pytest.mark.parametrize(
    "extra, message",
    [
        ("[sampler]\nn_iterations = 200\nburn_in = 100\n", "leaves 100 draws per chain"),
        ("[sampler]\nn_iterations = 2000\nburn_in = 1000\nthin = 900\n", "leaves 1 draws per chain"),
        ("[sampler]\nn_chains = 100000000\n", "GiB of memory"),
        ("[sampler]\nn_iterations = 100000000000\n", "likelihood evaluations per calibration"),
        ("[evidence]\nneval = 1000000000000\n", "at most 10,000,000"),
        ("[evidence]\ntmcmc_samples = 100000000\n", "at most 1,000,000"),
    ],
)
def test_check_refuses_sampler_settings_run_could_not_finish(extra, message):
    with pytest.raises(HsiloopError, match=message):
        parse_study(BASE + extra, "s.toml")


def test_check_refuses_names_and_sizes_that_break_files_or_hang():
    long = "m" * 300
    with pytest.raises(HsiloopError, match="at most 100 characters"):
        parse_study(BASE.replace("[models.PI]", f'[models."{long}"]'), "s.toml")
    with pytest.raises(HsiloopError, match="n_poles .*at most 20, received 100,000"):
        parse_study(BASE.replace('model = "SDOF"', 'model = "PolesZeros"\nn_poles = 100000'), "s.toml")
    lab = (
        'virtual_lab = { configuration = "A", seed = 1, occupant = { model = "SDOFBody", m = -1.0, c = 1.0, k = 1.0 } }'
    )
    with pytest.raises(HsiloopError, match=r"data\.virtual_lab\.occupant \(line 5\): SDOFBody: parameter 'm'"):
        parse_study(BASE.replace(LAB, lab), "s.toml")
    # A byte-order mark, as Windows editors write, is accepted.
    assert parse_study("\ufeff" + BASE, "s.toml").name == "x"


RECORDS = """[data]
records = [
  {{ condition = "empty", role = "D1", path = "{path}", force_column = 1, response_columns = [2], time_column = 0{extra} }},
  {{ condition = "empty", role = "D2", path = "{path}", force_column = 1, response_columns = [2], time_column = 0 }},
  {{ condition = "empty", role = "D3", path = "{path}", force_column = 1, response_columns = [2], time_column = 0 }},
  {{ condition = "occupied", role = "D1", path = "{path}", force_column = 1, response_columns = [2], time_column = 0 }},
  {{ condition = "occupied", role = "D2", path = "{path}", force_column = 1, response_columns = [2], time_column = 0 }},
  {{ condition = "occupied", role = "D3", path = "{path}", force_column = 1, response_columns = [2], time_column = 0 }},
]
"""


def _records_study(tmp_path: Path, path: str, extra: str = "") -> Path:
    study = tmp_path / "s.toml"
    study.write_text(BASE.replace("[data]\n" + LAB + "\n", RECORDS.format(path=path, extra=extra)))
    return study


@pytest.mark.parametrize(
    "extra, message",
    [
        (', skip_rows = "one"', "skip_rows .*expected an integer"),
        (", delimiter = 5", "delimiter .*expected a string, received 5"),
        (', delimiter = "abcd"', "delimiter .*expected at most 3 character"),
        (", sampling_rate_hz = 100.0", "time_column .*exactly one of 'time_column' and 'sampling_rate_hz'"),
        (", force_channel = 'f'", "force_channel .*not an option of the delimited format"),
    ],
)
def test_wrong_typed_reader_options_are_refused(tmp_path, extra, message):
    (tmp_path / "r.csv").write_text("t,f,a\n0,0,0\n")
    with pytest.raises(HsiloopError, match=message):
        load_study(_records_study(tmp_path, "r.csv", extra))


def test_a_fifo_or_a_device_is_refused_without_reading(tmp_path, capsys):
    fifo = tmp_path / "fifo.csv"
    os.mkfifo(fifo)
    study = _records_study(tmp_path, str(fifo))
    assert main(["check", str(study)]) == 2  # returns at once: a FIFO read would block forever
    assert "not a regular file" in capsys.readouterr().err
    assert main(["check", str(_records_study(tmp_path, "/dev/zero"))]) == 2
    assert "not a regular file" in capsys.readouterr().err
    assert main(["check", "/dev/zero"]) == 2
    assert "study file is not a regular file" in capsys.readouterr().err


def test_a_record_error_never_echoes_the_file(tmp_path, capsys):
    (tmp_path / "r.csv").write_text("t,f,a\n0,0,0\n0.1,secret-token-123,0\n")
    assert main(["check", str(_records_study(tmp_path, "r.csv"))]) == 2
    err = capsys.readouterr().err
    assert "secret-token" not in err and "line 3, column 1 counted from 0" in err and len(err.strip().splitlines()) == 1


def test_pretrigger_longer_than_the_record_is_refused(tmp_path):
    study = _study(tmp_path)
    study.write_text(study.read_text().replace("force_window_s = 0.2", "force_window_s = 0.2\npretrigger_s = 25.0"))
    with pytest.raises(HsiloopError, match="pretrigger_s .* must be shorter than the record"):
        prepare(load_study(study))


@pytest.mark.parametrize("setup", ["a file", "unwritable"])
def test_an_output_folder_that_cannot_be_written_is_one_line(tmp_path, capsys, setup):
    study = _study(tmp_path)
    if setup == "a file":
        (tmp_path / "afile").write_text("x")
        out = tmp_path / "afile" / "out"
    elif os.geteuid() != 0:
        (tmp_path / "ro").mkdir(mode=0o500)
        out = tmp_path / "ro" / "out"
    else:  # root writes into any folder whatever its mode; /proc takes no new folder from anyone
        out = Path("/proc") / f"hsiloop-test-{os.getpid()}" / "out"
    capsys.readouterr()
    assert main(["run", str(study), "--out", str(out), "--quiet", "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and err.startswith("hsiloop: error: --out")


def test_a_name_with_mathtext_runs_and_is_drawn_as_written(tmp_path):
    study = _study(tmp_path)
    study.write_text(
        study.read_text()
        .replace("[models.PI]", '[models."PI $\\\\frac{1}{2}$"]')
        .replace('[models.PD]\noccupant = "PD"\ncondition = "occupied"\npriors = "table_4_3"\n', "")
    )
    out = tmp_path / "out"
    assert main(["run", str(study), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert "PI $\\frac{1}{2}$" in summary["studies"]["tiny"]["models"]


def test_a_file_size_limit_mid_run_is_one_line_and_leaves_no_partial_file(tmp_path):
    """RLIMIT_FSIZE below a checkpoint's size: the write fails with EFBIG (Python ignores SIGXFSZ) in a stage."""
    import resource
    import subprocess
    import sys

    study = _study(tmp_path)
    out = tmp_path / "out"

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, 100_000))

    proc = subprocess.run(
        [sys.executable, "-m", "hsiloop.cli", "run", str(study), "--out", str(out), "--quiet", "-j", "1"],
        check=False,
        capture_output=True,
        text=True,
        preexec_fn=limit,
        timeout=300,
    )
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot write the results: File too large" in lines[0]
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")]
    assert not (out / "summary.json").exists()


def test_a_record_shorter_than_one_period_of_its_band_is_refused(tmp_path):
    # 0.9 s of records, a band from 0.5 Hz: the FRF's lines are 1.1 Hz apart, the band's lowest period 2 s.
    t = np.arange(0, 0.9, 1 / 200.0)
    force = np.where(t < 0.005, 1000.0, 0.0) + 1e-3 * np.random.default_rng(0).standard_normal(t.size)
    response = np.sin(2 * np.pi * 5 * t) * np.exp(-t) + 1e-3 * np.random.default_rng(1).standard_normal(t.size)
    path = tmp_path / "r.csv"
    path.write_text("t,f,a\n" + "\n".join(f"{a},{b},{c}" for a, b, c in zip(t, force, response)) + "\n")
    study = _records_study(tmp_path, "r.csv")
    text = study.read_text().replace(
        "[structure]",
        '[frf]\npretrigger_s = 0.0\nselection = { method = "band", '
        "omega_min_rad_s = 3.0, omega_max_rad_s = 60.0 }\n[structure]",
    )
    study.write_text(text)
    with pytest.raises(HsiloopError, match="shorter than one period of the lowest frequency"):
        prepare(load_study(study))


def test_a_record_above_the_size_limit_is_refused_before_reading(tmp_path):
    from hsiloop.io.files import MAX_RECORD_BYTES

    big = tmp_path / "huge.csv"
    with open(big, "wb") as handle:  # sparse: the size without the disk space
        handle.truncate(MAX_RECORD_BYTES + 1)
    with pytest.raises(HsiloopError, match="above the limit of 512 MiB"):
        prepare(load_study(_records_study(tmp_path, "huge.csv")))


@pytest.mark.slow
def test_ctrl_c_on_a_two_worker_run_is_one_line_keeps_completed_stages_and_leaves_no_worker(tmp_path):
    """SIGINT to the whole process group, as a terminal's Ctrl-C sends it: the workers ignore it, the parent stops
    them at once; one line on stderr, exit 130, completed checkpoints kept, and --resume finishes the run."""
    import signal
    import subprocess
    import sys
    import time

    study = _study(tmp_path)
    slow = (
        study.read_text()
        .replace("n_iterations = 400", "n_iterations = 40000")
        .replace("max_iterations = 400", "max_iterations = 40000")
    )
    study.write_text(slow.replace("n_tmcmc = 200", "n_tmcmc = 2000"))
    out = tmp_path / "out"
    command = [sys.executable, "-m", "hsiloop.cli", "run", str(study), "--out", str(out), "--quiet", "--workers", "2"]
    proc = subprocess.Popen(command, stderr=subprocess.PIPE, text=True, start_new_session=True)
    checkpoints = out / CHECKPOINTS
    deadline = time.monotonic() + 300
    while not list(checkpoints.glob("model_*.npz")) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.2)
    assert proc.poll() is None, "the run ended before it could be interrupted"
    done = {p.name for p in checkpoints.iterdir()}
    from .test_study import _children_of, _command_line

    workers = [p for p in _children_of(proc.pid) if "spawn_main" in _command_line(p)]
    assert len(workers) == 2, f"workers found when the first model finished: {workers}"
    os.killpg(proc.pid, signal.SIGINT)
    signalled = time.monotonic()
    _, err = proc.communicate(timeout=60)
    stopped_s = time.monotonic() - signalled
    # A running stage has minutes of sampling left: 2 s means the parent stopped it rather than waited.
    assert stopped_s < 2.0, f"the run took {stopped_s:.2f} s to stop after SIGINT"
    assert proc.returncode == 130 and len(err.strip().splitlines()) == 1 and "--resume" in err, (proc.returncode, err)
    assert done <= {p.name for p in checkpoints.iterdir()}
    time.sleep(1.5)
    left = [w for w in workers if "spawn_main" in _command_line(w)]
    assert left == [], f"workers left behind 1.5 s after the run stopped: {left}"


def test_a_changed_priors_file_changes_the_structures_fingerprint(tmp_path):
    from hsiloop.cli import main as cli_main

    study = _study(tmp_path)
    assert cli_main(["priors", str(study), "--out", str(tmp_path / "p.toml")]) == 0
    study.write_text(study.read_text().replace('priors = "table_3_1"', 'priors = { file = "p.toml" }'))
    before = stage_fingerprints(prepare(load_study(study)))
    text = (tmp_path / "p.toml").read_text()
    (tmp_path / "p.toml").write_text(
        text.replace('m = { distribution = "Normal", mu = ', 'm = { distribution = "Normal", mu = 1')
    )
    after = stage_fingerprints(prepare(load_study(study)))
    assert before["structure"] != after["structure"] and before["model/PI"] != after["model/PI"]
