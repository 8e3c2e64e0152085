"""URDF link/joint graphs that are not one tree: refused before yourdfpy builds its scene graph,
with one line naming the joint or link and the fix — through ``camplace plan`` (exit 2) and
through :func:`camplace.load_cell` (CellError). Every URDF here is written by hand in tmp_path,
next to a copy of tests/data/arm2_cell.toml, whose waypoints drive the joints ``pan`` and ``lift``.
"""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from camplace import CellError, load_cell
from camplace.cell.robot import check_kinematic_tree, parse_urdf_xml
from camplace.cli import main

DATA = Path(__file__).parent / "data"
BOX = '<collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision>'


def link(name):
    return f'<link name="{name}">{BOX}</link>'


def joint(name, parent, child, kind="revolute"):
    limit = '<limit lower="-3" upper="3" effort="1" velocity="1"/>' if kind == "revolute" else ""
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>{limit}</joint>')


def urdf(*elements):
    return '<?xml version="1.0"?>\n<robot name="hand">\n  ' + "\n  ".join(elements) + "\n</robot>\n"


ARM = (link("base"), link("post"), link("arm"), joint("pan", "base", "post"), joint("lift", "post", "arm"))

# id: (URDF text, substrings the one error line must contain: the fault, the joints/links, the fix)
FAULTS = {
    "two_parents": (urdf(*ARM, joint("closer", "arm", "post")),
                    ["link 'post' is the child of two joints ('pan' and 'closer')", "close a kinematic loop",
                     "remove one of the two joints"]),
    "ring_without_root": (urdf(*ARM, joint("closer", "arm", "base", "fixed")),
                          ["joints 'pan' → 'lift' → 'closer' close a kinematic loop",
                           "links 'base' → 'post' → 'arm' → 'base'", "remove one of these joints"]),
    "loop_beside_a_tree": (urdf(link("base"), link("post"), link("arm"), link("hand"), joint("pan", "base", "post"),
                                joint("lift", "arm", "hand"), joint("wrist", "hand", "arm")),
                           ["joints 'lift' → 'wrist' close a kinematic loop", "links 'arm' → 'hand' → 'arm'"]),
    "joint_on_itself": (urdf(link("base"), link("post"), joint("pan", "base", "post"), joint("lift", "post", "post")),
                        ["link 'post' is the child of two joints ('pan' and 'lift')"]),
    "lone_self_loop": (urdf(*ARM, link("spare"), joint("spin", "spare", "spare")),
                       ["joint 'spin' closes a kinematic loop", "links 'spare' → 'spare'"]),
    "missing_parent": (urdf(link("base"), link("post"), link("arm"), joint("pan", "base", "post"),
                            joint("lift", "pillar", "arm")),
                       ["joint 'lift' names parent link 'pillar', which the URDF does not define",
                        "add <link name=\"pillar\">", "links: 'base', 'post', 'arm'"]),
    "missing_child": (urdf(link("base"), link("post"), joint("pan", "base", "post"), joint("lift", "post", "forearm")),
                      ["joint 'lift' names child link 'forearm', which the URDF does not define"]),
    "no_parent_element": (urdf(link("base"), link("post"),
                               '<joint name="pan" type="fixed"><child link="post"/></joint>'),
                          ["joint 'pan' has no <parent link=\"...\"/>"]),
    "two_roots": (urdf(*ARM, link("stray")),
                  ["links 'base', 'stray' have no parent joint", "2 pieces", "join the others to the robot"]),
    "duplicate_link": (urdf(link("post"), *ARM), ["defines link 'post' twice"]),
    "duplicate_joint": (urdf(link("base"), link("post"), link("arm"), joint("pan", "base", "post"),
                             joint("pan", "post", "arm")),
                        ["defines joint 'pan' twice"]),
    "no_link": (urdf(), ["defines no <link>"]),
}


def _cell(tmp_path, text):
    (tmp_path / "hand.urdf").write_text(text)
    cell = tmp_path / "cell.toml"
    source = (DATA / "arm2_cell.toml").read_text()
    assert 'urdf = "arm2.urdf"' in source
    cell.write_text(source.replace('urdf = "arm2.urdf"', 'urdf = "hand.urdf"'))
    return cell


@pytest.mark.parametrize("case", sorted(FAULTS))
def test_graph_fault_through_cli_is_one_line_exit_2(tmp_path, capsys, case):
    text, needles = FAULTS[case]
    code = main(["plan", str(_cell(tmp_path, text)), "--out", str(tmp_path / "o"), "--no-cache", "--quiet"])
    out = capsys.readouterr()
    lines = out.err.strip().splitlines()
    assert code == 2, out.err
    assert len(lines) == 1 and lines[0].startswith("camplace: error: robot.urdf: "), out.err
    assert str(tmp_path / "hand.urdf") in lines[0]
    for needle in needles:
        assert needle in lines[0]
    assert "Traceback" not in out.err and "internal error" not in out.err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("case", ["two_parents", "ring_without_root", "missing_parent", "two_roots"])
def test_graph_fault_through_load_cell(tmp_path, case):
    text, needles = FAULTS[case]
    with pytest.raises(CellError) as info:
        load_cell(_cell(tmp_path, text))
    message = str(info.value)
    assert "\n" not in message and message.startswith("robot.urdf: ")
    for needle in needles:
        assert needle in message


def test_trees_in_any_element_order_load(tmp_path):
    """Children before parents, a link with two child joints, a fixed joint: one tree, accepted."""
    text = urdf(joint("lift", "post", "arm"), link("arm"), link("tip"), joint("tip_mount", "post", "tip", "fixed"),
                joint("pan", "base", "post"), link("post"), link("base"))
    path = tmp_path / "hand.urdf"
    path.write_text(text)
    assert check_kinematic_tree(parse_urdf_xml(path), path) == "base"
    cell = load_cell(_cell(tmp_path, text))
    bodies = {h.name: h for h in cell.hazards}
    assert set(bodies) == {"arm", "base", "post", "tip", "gripper"} and cell.steps == 12
    # forward kinematics ran through the reordered joints: the base stays, the arm moves
    assert np.ptp(bodies["base"].vertices, axis=0).max() == 0.0
    assert np.ptp(bodies["arm"].vertices, axis=0).max() > 0.01


def test_the_shipped_arm_is_a_tree():
    assert check_kinematic_tree(parse_urdf_xml(DATA / "arm2.urdf"), DATA / "arm2.urdf") == "base"


def test_loop_through_the_camplace_process(tmp_path):
    """The installed entry point, in its own process: exit status 2 and one line on stderr."""
    cell = _cell(tmp_path, FAULTS["ring_without_root"][0])
    proc = subprocess.run([sys.executable, "-m", "camplace", "plan", str(cell), "--out", str(tmp_path / "o"),
                           "--no-cache", "--quiet"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "joints 'pan' → 'lift' → 'closer' close a kinematic loop" in lines[0], proc.stderr
    assert proc.stdout == "" and not (tmp_path / "o").exists()
