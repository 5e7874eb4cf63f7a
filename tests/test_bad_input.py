"""Bad input to the command line: one line naming the file, key or argument and the rule,
exit code 2, before any compile, no traceback, nothing written."""

from pathlib import Path

import pytest
import yaml

from cooptele.cli import main

ROOT = Path(__file__).resolve().parents[1]
PAPER = (ROOT / "configs" / "paper.yaml").read_text()
MISSION = str(ROOT / "configs" / "mission.yaml")


def _scenario(tmp, name, text):
    p = tmp / name
    p.write_bytes(text) if isinstance(text, bytes) else p.write_text(text)
    return str(p)


def _with(tmp, name, **sections):
    raw = yaml.safe_load(PAPER)
    for key, value in sections.items():
        node = raw
        *parents, leaf = key.split("__")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return _scenario(tmp, name, yaml.safe_dump(raw))


def _sweep(tmp, name, **body):
    return _scenario(tmp, name, yaml.safe_dump({"base": str(ROOT / "configs" / "paper.yaml"), "samples": 2, **body}))


# (argv builder from the tmp folder and its out folder, what the one line must say)
CASES = {
    "missing file": (lambda t, o: ["fly", str(t / "nope.yaml"), "--out", o], "nope.yaml: no such scenario file"),
    "binary file": (lambda t, o: ["fly", _scenario(t, "b.yaml", b"\xff\xfe\x00\x81 binary"), "--out", o],
                    "not a text file"),
    "yaml syntax": (lambda t, o: ["fly", _scenario(t, "s.yaml", "vehicles: [1, 2\n"), "--out", o], "not valid YAML"),
    "top-level list": (lambda t, o: ["fly", _scenario(t, "l.yaml", "- 1\n- 2\n"), "--out", o],
                       "the top level must be a mapping"),
    "empty file": (lambda t, o: ["fly", _scenario(t, "e.yaml", "\n# nothing\n"), "--out", o], "empty scenario file"),
    "duplicate key": (lambda t, o: ["fly", _scenario(t, "d.yaml", PAPER + "\ngains:\n  epsilon: 0.5\n"), "--out", o],
                      "duplicate key 'gains' at line"),
    "unknown key": (lambda t, o: ["fly", _with(t, "u.yaml", vehicles__masss=1.0), "--out", o],
                    "vehicles.masss: Extra inputs are not permitted"),
    "negative mass": (lambda t, o: ["fly", _with(t, "n.yaml", vehicles__mass=-0.7), "--out", o],
                      "vehicles.mass: Input should be greater than 0"),
    "inf vehicle mass": (lambda t, o: ["fly", _scenario(t, "i.yaml", PAPER.replace("mass: 0.7", "mass: .inf")), "--out", o],
                         "vehicles.mass: Input should be a finite number"),
    "inf object mass": (lambda t, o: ["fly", _scenario(t, "io.yaml", PAPER.replace("mass: 2.4", "mass: .inf")), "--out", o],
                        "object.mass: Input should be a finite number"),
    "nan position": (lambda t, o: ["fly", PAPER_PATH, "--set", "initial.position=[0, .nan, 0]", "--out", o],
                     "initial.position.1: Input should be a finite number"),
    "inf epsilon": (lambda t, o: ["fly", PAPER_PATH, "--set", "gains.epsilon=.inf", "--out", o],
                    "gains.epsilon: Input should be a finite number"),
    "inf duration": (lambda t, o: ["fly", PAPER_PATH, "--set", "reference.duration=.inf", "--out", o],
                     "reference.duration: Input should be a finite number"),
    "number as string": (lambda t, o: ["fly", PAPER_PATH, "--set", "vehicles.mass='0.7'", "--out", o],
                         "vehicles.mass: expected a number, not str '0.7'"),
    "bool as number": (lambda t, o: ["fly", PAPER_PATH, "--set", "gains.epsilon=true", "--out", o],
                       "gains.epsilon: expected a number, not bool True"),
    "override without =": (lambda t, o: ["fly", PAPER_PATH, "--set", "gains.epsilon", "--out", o],
                           "override 'gains.epsilon': expected KEY=VALUE"),
    "unknown override": (lambda t, o: ["fly", PAPER_PATH, "--set", "gains.kpp=1", "--out", o],
                         "gains.kpp: Extra inputs are not permitted"),
    "unknown shape": (lambda t, o: ["fly", PAPER_PATH, "--set", "object.shape=torus", "--out", o],
                      "object.shape: unknown shape 'torus'"),
    "unknown allocator": (lambda t, o: ["fly", PAPER_PATH, "--set", "allocation.solver=qp", "--out", o],
                          "allocation.solver: unknown allocator 'qp'"),
    "rotor discs overlap": (lambda t, o: ["fly", PAPER_PATH, "--set", "vehicles.count=5", "--set", "contacts.offsets=null", "--out", o],
                            "use contacts.tool_length >= 0.27"),
    "absurd tool length": (lambda t, o: ["fly", PAPER_PATH, "--set", "contacts.tool_length=1e6", "--out", o],
                           "contacts.tool_length: Input should be less than or equal to 5"),
    "out is a file": (lambda t, o: ["fly", PAPER_PATH, "--out", _scenario(t, "f.txt", "x")],
                      "exists and is not a folder"),
    "out cannot be made": (lambda t, o: ["fly", PAPER_PATH, "--out", str(Path(_scenario(t, "g.txt", "x")) / "sub")],
                           "cannot create the folder"),
    "sweep given to fly": (lambda t, o: ["fly", str(ROOT / "configs/sweeps/offsets_ci.yaml"), "--out", o],
                           "this is a sweep file"),
    "bad offsets choice": (lambda t, o: ["fly", PAPER_PATH, "--offsets", "bogus", "--out", o], "'--offsets'"),
    "zero progress chunk": (lambda t, o: ["fly", PAPER_PATH, "--chunk", "0", "--out", o], "'--chunk'"),
    "scenario given to sweep": (lambda t, o: ["sweep", PAPER_PATH, "--out", o], "this is a scenario file, not a sweep"),
    "sweep based on itself": (lambda t, o: ["sweep", _scenario(t, "self.yaml", "base: self.yaml\nsamples: 2\n"), "--out", o],
                              "base (self.yaml): "),
    "missing sweep": (lambda t, o: ["sweep", str(t / "none.yaml"), "--out", o], "no such sweep file"),
    "empty grid axis": (lambda t, o: ["sweep", _sweep(t, "g.yaml", grid={"gains.epsilon": []}), "--out", o],
                        "grid.gains.epsilon: empty axis"),
    "zero lanes": (lambda t, o: ["sweep", _sweep(t, "z.yaml"), "--lanes", "0", "--out", o], "'--lanes'"),
    "sweep out is a file": (lambda t, o: ["sweep", _sweep(t, "o.yaml"), "--out", _scenario(t, "h.txt", "x")],
                            "exists and is not a folder"),
    "negative time limit": (lambda t, o: ["mission", MISSION, "--time-limit", "-1", "--out", o], "'--time-limit'"),
    "zero time limit": (lambda t, o: ["mission", MISSION, "--time-limit", "0", "--out", o], "'--time-limit'"),
    "negative seed": (lambda t, o: ["mission", MISSION, "--seed", "-1", "--out", o], "'--seed'"),
    "zero subjects": (lambda t, o: ["study", MISSION, "--subjects", "0", "--out", o], "'--subjects'"),
    "negative subjects": (lambda t, o: ["study", MISSION, "--subjects", "-3", "--out", o], "'--subjects'"),
    "zero study chunk": (lambda t, o: ["study", MISSION, "--chunk", "0", "--out", o], "'--chunk'"),
    "sweep given to study": (lambda t, o: ["study", str(ROOT / "configs/sweeps/offsets_ci.yaml"), "--out", o],
                             "this is a sweep file"),
    "unknown command": (lambda t, o: ["flyy", PAPER_PATH], "No such command 'flyy'"),
    "report on a folder without a run": (lambda t, o: ["report", str(t)], "holds no finished run"),
    "report on no folder": (lambda t, o: ["report", o], "no such folder"),
    "report with an unknown notebook": (lambda t, o: ["report", _fly_dir(t), "--notebook", "nope"],
                                        "--notebook nope: no such notebook"),
    "report out not html": (lambda t, o: ["report", _fly_dir(t), "--out", o], "must be an .html file"),
    "render odd width": (lambda t, o: ["render", str(t), "--width", "321"], "must be even"),
    "render bad suffix": (lambda t, o: ["render", str(t), "--out", o + ".avi"], "must be .mp4 or .gif"),
    "render on a folder without a run": (lambda t, o: ["render", str(t), "--out", str(t / "v.mp4")],
                                         "holds no finished run"),
}
PAPER_PATH = str(ROOT / "configs" / "paper.yaml")


def _fly_dir(tmp):
    """A folder that looks like a fly run (its trajectory is never read before the refusal)."""
    d = tmp / "flight"
    d.mkdir()
    (d / "trajectory.npz").write_bytes(b"")
    return str(d)


def test_the_table_is_large():
    assert len(CASES) >= 30


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input_gets_one_line_and_exit_2(name, tmp_path, capsys):
    build, expect = CASES[name]
    out = tmp_path / "out"
    before = set(tmp_path.rglob("*"))
    argv = build(tmp_path, str(out))
    made = set(tmp_path.rglob("*")) - before  # the inputs the case itself wrote
    code = main(argv)
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert code == 2, (code, captured.err)
    assert len(lines) == 1, captured.err
    assert expect in lines[0], lines[0]
    assert "Traceback" not in captured.err + captured.out
    assert not out.exists()  # nothing left behind
    assert set(tmp_path.rglob("*")) - before == made
