"""The printable parts (printing.py): watertight solids of the genome's size plus fin and
servo end, the servo in its pocket with the configured clearance, and the assembly's hinge axes
on the MJCF's joint axes; parts.csv and `mjx-gripper export` end to end."""

import csv
import sys

import numpy as np
import pytest

pytest.importorskip("trimesh")
pytest.importorskip("manifold3d")

from manifold3d import Manifold  # noqa: E402

from mjx_gripper import cli, printing  # noqa: E402
from mjx_gripper.config import ConfigError, load_config, to_toml  # noqa: E402
from mjx_gripper.genome import Genome, save_json  # noqa: E402
from mjx_gripper.io import atomic  # noqa: E402
from mjx_gripper.io.mjcf_export import hand_mjcf  # noqa: E402
from mjx_gripper.io.run_dir import RunDir  # noqa: E402
from mjx_gripper.reference import load_reference_hands  # noqa: E402

TOL = 0.1  # mm: the tolerance on sizes and axes
PROBE = 0.05  # mm, side of the cube that asks whether a point is in a solid


def reference_genome(name: str = "medium_sphere") -> Genome:
    h = load_reference_hands()[name]
    return Genome(h.active, h.length, h.height)


def random_genome(seed: int, cfg) -> Genome:
    """A hand with random chains and sizes within the world's bounds (numpy: no jax needed)."""
    rng = np.random.default_rng(seed)
    w = cfg.world
    depth = rng.integers(0, 4, size=5)
    depth[rng.integers(5)] = 3  # at least one full finger
    active = np.arange(3)[None, :] < depth[:, None]
    length = np.where(active, rng.uniform(w.length_min, w.length_max, (5, 3)), 0.0)
    height = np.where(active, rng.uniform(w.height_min, w.height_max, (5, 3)), 0.0)
    return Genome(active, length.astype(np.float32), height.astype(np.float32))


@pytest.fixture(scope="module")
def cfg():
    return load_config()


@pytest.fixture(scope="module", params=["medium_sphere", 0, 1])
def hand(request, cfg, tmp_path_factory):
    """(genome, parts, MJCF model and data at the open pose) of a reference and random hands;
    the MJCF is best_hand.xml as `evolve` writes it, read back from the file."""
    genome = (reference_genome(request.param) if isinstance(request.param, str)
              else random_genome(request.param, cfg))
    xml = tmp_path_factory.mktemp("xml") / "best_hand.xml"
    xml.write_text(hand_mjcf(cfg, genome))
    import mujoco

    model = mujoco.MjModel.from_xml_path(str(xml))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY,
                                                                "start"))
    mujoco.mj_forward(model, data)
    return genome, printing.hand_parts(cfg, genome), model, data


def test_every_part_is_a_watertight_consistently_wound_solid(hand):
    _, parts, _, _ = hand
    for part in parts:
        mesh = printing.to_trimesh(part.solid)
        assert mesh.is_watertight and mesh.is_winding_consistent, part.name
        assert mesh.is_volume and mesh.volume > 0, part.name
        assert len(part.solid.decompose()) == 1, part.name  # one piece
        np.testing.assert_allclose(mesh.volume, part.solid.volume(), rtol=1e-6)


def test_bounding_boxes_are_the_genomes_block_plus_fin_and_servo_end(hand, cfg):
    genome, parts, _, _ = hand
    d = printing.dims(cfg)
    r = d.knuckle_radius
    blocks = {f"block_{s}_{k}": (ln, ht) for s, k, ln, ht in printing.hand_blocks(genome)}
    assert {p.name for p in parts} == {"palm", *blocks}
    for part in parts:
        lo = np.array(part.solid.bounding_box()[:3])
        hi = np.array(part.solid.bounding_box()[3:])
        if part.name == "palm":
            # the disc, and the mounts' lugs below its underside and past its rim
            assert abs(lo[2] - (-d.palm_thickness / 2 - r)) < TOL
            assert abs(hi[2] - d.palm_thickness / 2) < TOL
            assert abs(hi[0] - (d.palm_radius + r)) < TOL  # slot 0's mount, on +x
            continue
        length, height = blocks[part.name]
        assert (part.length, part.height) == (length, height)
        want_lo = np.array([-height, -d.width / 2, -length - r])  # lugs below the bottom end
        want_hi = np.array([r, d.width / 2, r])  # the fin's knuckle around the top hinge
        np.testing.assert_allclose(lo, want_lo, atol=TOL)
        np.testing.assert_allclose(hi, want_hi, atol=TOL)


def _grown(box, by: float):
    lo, hi = np.array(box.bounding_box()[:3]), np.array(box.bounding_box()[3:])
    return Manifold.cube(tuple(hi - lo + 2 * by)).translate(tuple(lo - by))


def test_the_servo_fits_its_pocket_with_the_configured_clearance(hand, cfg):
    genome, parts, _, _ = hand
    d = printing.dims(cfg)
    by_name = {p.name: p for p in parts}
    c = d.servo_clearance
    for s, k, length, height in printing.hand_blocks(genome):
        piece = by_name[f"block_{s}_{k}"].solid
        servo = printing.servo_box(d, length, height)
        assert (servo - printing.pocket_box(d, length, height)).is_empty()
        assert (servo ^ piece).is_empty()  # no interference
        assert (_grown(servo, c - 0.01) ^ piece).is_empty()  # the gap is at least c ...
        assert not (_grown(servo, c + 0.01) ^ piece).is_empty()  # ... and no more


def _solid_at(solid, point) -> bool:
    probe = Manifold.cube((PROBE,) * 3).translate(tuple(np.asarray(point) - PROBE / 2))
    return not (probe ^ solid).is_empty()


def _normals(axis):
    n1 = np.cross(axis, [0.3, 0.5, 0.8])
    n1 /= np.linalg.norm(n1)
    n2 = np.cross(axis, n1)
    return [n1, -n1, n2, -n2]


def test_the_assemblys_hinge_axes_are_the_mjcfs_joint_axes(hand, cfg):
    """Per hinge, the printed axis (the pin holes of the fin and of the lugs it turns in) lies on
    the MJCF joint's axis at the open pose within 0.1 mm: the axis line's points are in the
    holes, and the material begins within 0.1 mm of the hole's radius all round."""
    _, parts, model, data = hand
    d = printing.dims(cfg)
    poses = printing.hand_poses(model, data)
    mjcf = printing.joint_axes(model, data)
    placed = {p.name: printing.place(p.solid, poses[p.name]) for p in parts}
    claimed = {}
    for part in parts:
        for name, anchor, axis in printing.part_axes(d, part, poses[part.name]):
            claimed.setdefault(name, []).append((anchor, axis))
    assert set(mjcf) == {f"hinge_{p.slot}_{p.depth}" for p in parts if p.slot is not None}
    fin_band = [-d.knuckle_half / 2, 0.0, d.knuckle_half / 2]
    lug_mid = (d.knuckle_half + d.gap + d.width / 2) / 2
    for name, (anchor, axis) in mjcf.items():
        s, k = map(int, name.split("_")[1:])
        for a, u in claimed[name]:  # the parts' own account of their axes
            off = a - anchor
            assert np.linalg.norm(off - off @ axis * axis) < TOL, name
            # parallel: the file's quaternions carry ~1e-7 rad (1e-6 mm over a block's width)
            assert np.linalg.norm(np.cross(u, axis)) < 1e-5, name
        fin = placed[f"block_{s}_{k}"]
        lugs = placed["palm" if k == 0 else f"block_{s}_{k - 1}"]
        for solid, band in ((fin, fin_band), (lugs, [-lug_mid, lug_mid])):
            for t in band:
                p = anchor + t * axis
                assert not _solid_at(solid, p), name
                for n in _normals(axis):
                    assert not _solid_at(solid, p + (d.hole_radius - TOL) * n), name
                    assert _solid_at(solid, p + (d.hole_radius + TOL) * n), name


def test_a_block_too_small_for_the_servo_is_refused_in_one_line(cfg):
    narrow = load_config(overrides={"print.servo_width": 0.0135})
    with pytest.raises(printing.PrintError) as e:
        printing.hand_parts(narrow, reference_genome())
    msg = str(e.value)
    assert "\n" not in msg and "block_0_0" in msg and "servo pocket" in msg
    tall = load_config(overrides={"print.servo_height": 0.030})  # taller than small blocks
    rows = [p.servo_fit for p in printing.hand_parts(tall, random_genome(0, cfg))]
    assert any(r.startswith("servo") and "proud" in r for r in rows)


@pytest.mark.parametrize("override, field", [
    ({"print.circular_segments": 30}, "print.circular_segments"),
    ({"print.knuckle_radius": 0.002}, "print.knuckle_radius"),
    ({"print.servo_clearance": -0.001}, "print.servo_clearance"),
    ({"print.density": 0.0}, "print.density"),
])
def test_print_config_errors_are_one_line_naming_the_field(override, field):
    with pytest.raises(ConfigError) as e:
        load_config(overrides=override)
    assert "\n" not in str(e.value) and str(e.value).startswith(field)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, cfg):
    """A run directory holding the reference hand 'medium_sphere' (nothing evolved)."""
    rd = RunDir(tmp_path_factory.mktemp("print") / "run")
    rd.path.mkdir()
    atomic.write_text(rd.config_path, to_toml(cfg))
    save_json(rd.best_genome_path, reference_genome())
    return rd


def test_export_writes_every_part_the_assembly_and_parts_csv(run_dir, cfg, capsys):
    assert cli.main(["export", "--run", str(run_dir.path)]) == 0
    out = capsys.readouterr().out
    genome = reference_genome()
    blocks = printing.hand_blocks(genome)
    paths = [run_dir.print_palm_path, *(run_dir.print_block_path(s, k) for s, k, _, _ in blocks),
             run_dir.print_assembly_path, run_dir.print_picture_path, run_dir.print_parts_path]
    for path in paths:
        assert path.stat().st_size > 0 and f"wrote {path}" in out
    import trimesh

    for path in paths[:-2]:
        mesh = trimesh.load_mesh(path)
        assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0, path
    with open(run_dir.print_parts_path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == printing.PART_FIELDS
    assert [r["part"] for r in rows] == ["palm", *(f"block_{s}_{k}" for s, k, _, _ in blocks)]
    density = cfg.print.density / 1000
    for row, (_, _, length, height) in zip(rows[1:], blocks, strict=True):
        assert float(row["length_mm"]) == pytest.approx(length, abs=1e-3)
        assert float(row["height_mm"]) == pytest.approx(height, abs=1e-3)
        assert float(row["width_mm"]) == pytest.approx(cfg.world.block_width * 1000)
        assert row["servo_fit"] == printing.FIT_OK
    for row in rows:
        volume = trimesh.load_mesh(run_dir.print_dir / f"{row['part']}.stl").volume / 1000
        assert float(row["volume_cm3"]) == pytest.approx(volume, abs=1e-3)
        assert float(row["mass_g"]) == pytest.approx(volume * density, abs=2e-3)
        assert float(row["density_g_cm3"]) == pytest.approx(density)


def test_export_of_no_run_dir_or_a_damaged_one_is_one_line(tmp_path, capsys):
    assert cli.main(["export", "--run", str(tmp_path / "missing")]) == cli.EXIT_USAGE
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "no config.toml" in err
    rd = RunDir(tmp_path / "run")
    rd.path.mkdir()
    rd.config_path.write_text(to_toml(load_config()))
    rd.best_genome_path.write_text("{not json")
    assert cli.main(["export", "--run", str(rd.path)]) == cli.EXIT_FAULT
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "damaged" in err and "best_genome.json" in err


def test_export_without_the_print_libraries_says_how_to_install(run_dir, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "manifold3d", None)  # `import manifold3d` now fails
    assert cli.main(["export", "--run", str(run_dir.path)]) == cli.EXIT_FAULT
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "manifold3d" in err and "pip install -e '.[print]'" in err


def test_print_settings_do_not_stop_a_resume():
    """The parts' dimensions do not change the evolution: a run resumes with others."""
    from mjx_gripper.io.run_dir import resume_mismatches

    stored = load_config()
    assert resume_mismatches(stored, load_config(overrides={"print.servo_width": 0.0125})) == []
    assert resume_mismatches(stored, load_config(overrides={"grasp_test.tolerance": 0.02})) == [
        "grasp_test.tolerance"]  # the pull term (fitness.pull) depends on it
