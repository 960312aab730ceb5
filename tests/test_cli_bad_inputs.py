"""Every bad command-line input: exit 2, one line on stderr naming the parameter, no traceback, no work lost."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import pytest

from cli_bad_inputs import CASES, Case, markdown
from rampc.cli.main import main


@pytest.fixture
def places(tmp_path: Path) -> dict[str, str]:
    f = tmp_path / "file.txt"
    f.write_text("not toml [[[\n")
    d = tmp_path / "d"
    d.mkdir()
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    earlier = tmp_path / "earlier"
    earlier.mkdir()
    (earlier / "summary.json").write_text("{}")
    notdb = tmp_path / "not.db"
    notdb.write_text("hello, I am text")
    empty = tmp_path / "empty.db"
    empty.write_text("")
    return {"file": str(f), "dir": str(d), "foreign": str(foreign), "earlier": str(earlier), "notdb": str(notdb),
            "emptyfile": str(empty), "tmp": str(tmp_path)}


#: the CLI's work: each command calls one of these after its checks; a refusal must come before any of them
WORK = [("rampc.experiments.analysis", "analyze"), ("rampc.experiments.analysis", "validate_l1"),
        ("rampc.experiments.tube_validation", "validate_tube"), ("rampc.experiments.reproduce", "reproduce"),
        ("rampc.experiments.characterize", "characterize"), ("rampc.experiments.runner", "run_tracking"),
        ("rampc.experiments.runner", "run_obstacle"), ("rampc.experiments.authority", "run_authority"),
        ("rampc.campaigns.engine", "run_sweep"), ("rampc.campaigns.report", "sweep_report")]


class WorkStarted(Exception):
    pass


def _stand_ins(monkeypatch, keep: str = "") -> list[str]:
    """The names of the work functions a command called (each but ``keep`` raises :class:`WorkStarted` instead of
    working): "refused before the work" is then a fact of the call, not a time."""
    import importlib

    started: list[str] = []
    for mod, name in WORK:
        if name == keep:
            continue
        def stand_in(*args, _name=name, **kwargs):
            started.append(_name)
            raise WorkStarted(_name)
        monkeypatch.setattr(importlib.import_module(mod), name, stand_in)
    return started


@pytest.fixture
def work(monkeypatch) -> list[str]:
    return _stand_ins(monkeypatch)


def _argv(case: Case, places: dict[str, str], i: int) -> list[str]:
    tmp = Path(places["tmp"])
    subs = dict(places)
    if case.toml:
        p = tmp / f"case{i}.toml"
        p.write_text(case.toml)
        subs["cfg"] = subs["spec"] = str(p)
    return shlex.split(case.cmd.format(**subs))


def test_table_has_more_than_100_cases() -> None:
    assert len(CASES) >= 100


@pytest.mark.parametrize("i", range(len(CASES)), ids=[c.cmd[:40] for c in CASES])
def test_bad_input_exits_2_with_one_line(i: int, places, monkeypatch, capsys) -> None:
    case = CASES[i]
    work = _stand_ins(monkeypatch, keep=case.in_work)
    argv = _argv(case, places, i)
    code = main(argv)
    out, err = capsys.readouterr()
    assert not work, f"{case.cmd}: {work} started before the input was refused"
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("rampc: characterising")]
    assert code == 2, f"{case.cmd}: exit {code}; stderr: {err!r}"
    assert "Traceback" not in err and "Traceback" not in out
    assert len(lines) == 1, f"{case.cmd}: expected one line, got {lines!r}"
    assert case.names in lines[0], f"{case.cmd}: {lines[0]!r} does not name {case.names!r}"


def test_workers_minus_one_and_huge_grid_refused_before_the_sweep(places, work, capsys) -> None:
    spec = Path(places["tmp"]) / "huge.toml"
    spec.write_text('name = "h"\nseeds = 1\n[grid]\n' + "".join(
        f'"plant.p{i}" = [{", ".join(str(j) for j in range(10))}]\n' for i in range(10)))
    for argv in (["sweep", str(spec), "--workers", "-1"], ["sweep", str(spec), "--db", f"{places['dir']}/h.db"]):
        assert main(argv) == 2
    assert not work
    capsys.readouterr()


def test_existing_out_file_is_refused_before_the_run(places, work, capsys) -> None:
    """`track --out FILE` used to run first and crash with FileExistsError after it (the result lost)."""
    assert main(["track", "--trajectory", "circle", "--controller", "rampc", "--out", places["file"]]) == 2
    assert not work
    assert Path(places["file"]).read_text() == "not toml [[[\n"  # untouched
    capsys.readouterr()


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux's /proc")
@pytest.mark.parametrize("cmd", ["track", "characterize", "obstacle", "reproduce"])
def test_out_where_no_folder_can_be_created_is_refused_before_the_run(cmd, work, capsys) -> None:
    """/proc takes no new folder, not even from root, whom a permission test (os.access) lets through: `track` and
    `characterize` then ran first and lost their results to a FileNotFoundError."""
    assert main([cmd, "--out", "/proc/rampc-out/sub"]) == 2
    assert not work
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out '/proc/rampc-out/sub' is not writable" in err and "'/proc'" in err
    assert main([cmd, "--out", "/proc"]) == 2  # an existing folder that takes nothing: the same, without a parent
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out '/proc' is not writable (" in err and "nothing can be created" not in err
    assert not work


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="needs /dev/zero")
def test_a_device_as_config_is_named_as_such(capsys) -> None:
    """/dev/zero is not a directory (the message said so): a file that is not a regular one is refused as that."""
    assert main(["analyze", "--config", "/dev/zero"]) == 2
    assert "--config '/dev/zero' is not a regular file" in capsys.readouterr().err


def test_internal_error_is_one_line_and_debug_shows_traceback(monkeypatch, capsys) -> None:
    import rampc.experiments.analysis as analysis

    def boom(cfg):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(analysis, "analyze", boom)
    assert main(["analyze"]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--debug" in err and "Traceback" not in err
    with pytest.raises(ZeroDivisionError):
        main(["analyze", "--debug"])


def test_allow_large_lifts_a_limit(places, capsys) -> None:
    cfg = Path(places["tmp"]) / "big.toml"
    cfg.write_text("[tracking]\nduration_s = 4000.0\n")
    assert main(["analyze", "--config", str(cfg), "--json"]) == 2
    capsys.readouterr()
    try:
        assert main(["analyze", "--config", str(cfg), "--json", "--allow-large"]) == 0
    finally:
        import os

        os.environ.pop("RAMPC_ALLOW_LARGE", None)
    assert json.loads(capsys.readouterr().out)["axes"]


def test_validate_l1_counts_are_not_vacuous(capsys) -> None:
    assert main(["validate", "l1", "--runs", "-1"]) == 2
    assert main(["validate", "l1", "--runs", "0"]) == 2
    capsys.readouterr()


def test_readme_troubleshooting_table_is_generated_from_the_cases() -> None:
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    a, b = "<!-- troubleshooting:start -->", "<!-- troubleshooting:end -->"
    table = readme[readme.index(a) + len(a) : readme.index(b)].strip()
    assert table == markdown().strip(), "regenerate with: python tests/cli_bad_inputs.py"
