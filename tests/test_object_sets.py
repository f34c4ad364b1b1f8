"""Object sets: ycb-proxy against the published YCB table, the procedural `random` set, mesh import."""

from __future__ import annotations

import json
import os
import re
import signal
import time

import numpy as np
import pytest
import trimesh
from scipy.spatial import ConvexHull

from bgr.objects import importer, procedural
from bgr.objects.importer import ImportOptions, ObjectImportError, import_folder
from bgr.objects.library import materialize, object_set
from bgr.objects.mesh import convex_hull, object_extent, object_volume, stable_rest_pose
from bgr.objects.spec import ObjectSpec
from bgr.objects.ycb import DENSE, SPHERICAL, ycb_objects, ycb_table


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    """Every test writes its meshes and imports under its own cache folder."""
    monkeypatch.setenv("BGR_CACHE_DIR", str(tmp_path / "cache"))
    procedural.random_objects.cache_clear()
    yield
    procedural.random_objects.cache_clear()


# ------------------------------------------------------------------ ycb-proxy
# The 78 google_16k models of ManiSkill's mani_skill2_ycb set (YCB's 79 scans less 027_skillet).
YCB_78 = """002_master_chef_can 003_cracker_box 004_sugar_box 005_tomato_soup_can 006_mustard_bottle
007_tuna_fish_can 008_pudding_box 009_gelatin_box 010_potted_meat_can 011_banana 012_strawberry 013_apple
014_lemon 015_peach 016_pear 017_orange 018_plum 019_pitcher_base 021_bleach_cleanser 022_windex_bottle
024_bowl 025_mug 026_sponge 028_skillet_lid 029_plate 030_fork 031_spoon 032_knife 033_spatula
035_power_drill 036_wood_block 037_scissors 038_padlock 040_large_marker 042_adjustable_wrench
043_phillips_screwdriver 044_flat_screwdriver 048_hammer 050_medium_clamp 051_large_clamp
052_extra_large_clamp 053_mini_soccer_ball 054_softball 055_baseball 056_tennis_ball 057_racquetball
058_golf_ball 059_chain 061_foam_brick 062_dice 063-a_marbles 063-b_marbles 065-a_cups 065-b_cups 065-c_cups
065-d_cups 065-e_cups 065-f_cups 065-g_cups 065-h_cups 065-i_cups 065-j_cups 070-a_colored_wood_blocks
070-b_colored_wood_blocks 071_nine_hole_peg_test 072-a_toy_airplane 072-b_toy_airplane 072-c_toy_airplane
072-d_toy_airplane 072-e_toy_airplane 073-a_lego_duplo 073-b_lego_duplo 073-c_lego_duplo 073-d_lego_duplo
073-e_lego_duplo 073-f_lego_duplo 073-g_lego_duplo 077_rubiks_cube""".split()

# Calli et al. 2015 (IEEE RAM), object table, grams.
PUBLISHED_G = {"002_master_chef_can": 414, "005_tomato_soup_can": 349, "010_potted_meat_can": 370,
               "006_mustard_bottle": 603, "025_mug": 118, "035_power_drill": 895, "048_hammer": 665,
               "013_apple": 68, "056_tennis_ball": 58, "065-a_cups": 13, "065-j_cups": 38, "077_rubiks_cube": 94,
               "021_bleach_cleanser": 1131, "026_sponge": 6.2}


def test_ycb_proxy_is_the_78_object_list_with_ids_and_names():
    objs = object_set("ycb-proxy")
    assert [o.name for o in objs] == YCB_78
    ids = [e.id for e in ycb_table()]
    assert len(set(ids)) == 78 and all(re.fullmatch(r"\d{3}(-[a-z])?", i) for i in ids)
    assert all(e.name == f"{e.id}_{e.name.split('_', 1)[1]}" and e.spec.name == e.name for e in ycb_table())
    assert "027_skillet" not in ids and "001_chips_can" not in [o.name for o in objs]


def test_ycb_masses_equal_the_published_table():
    by_name = {e.name: e for e in ycb_table()}
    for name, grams in PUBLISHED_G.items():
        assert by_name[name].spec.mass == pytest.approx(grams / 1000.0, abs=1e-12), name
        assert by_name[name].mass_source == "calli2015"
    estimated = {e.name for e in ycb_table() if e.mass_source == "estimated"}
    assert estimated == {n for n in YCB_78 if n[:3] in ("063", "072", "073")}      # the table gives no mass for them


def test_ycb_densities_are_plausible_and_exceptions_are_named():
    too_dense = set()
    for o in ycb_objects():
        rho = o.mass / object_volume(o)
        assert 20.0 <= rho <= 9000.0, (o.name, rho)
        if rho > 3000.0:
            too_dense.add(o.name)
    assert too_dense == set(DENSE)      # every proxy above 3000 kg/m^3 is a listed solid-metal object


def _part_mesh(part) -> trimesh.Trimesh:
    """A tessellated mesh of one compound part in the object frame (independent of bgr's mass code)."""
    if part.shape == "box":
        m = trimesh.creation.box(extents=[2 * s for s in part.size])
    elif part.shape == "cylinder":
        m = trimesh.creation.cylinder(radius=part.size[0], height=2 * part.size[1], sections=96)
    elif part.shape == "sphere":
        m = trimesh.creation.icosphere(subdivisions=4, radius=part.size[0])
    elif part.shape == "mesh":
        v, f = convex_hull(part.mesh_file, part.size[0])
        m = trimesh.Trimesh(v, f)
    else:
        raise AssertionError(part.shape)
    t = trimesh.transformations.quaternion_matrix(part.quat)
    t[:3, 3] = part.pos
    m.apply_transform(t)
    return m


def _assert_parts_do_not_overlap(spec: ObjectSpec, rtol=1e-3):
    meshes = [_part_mesh(p) for p in spec.world_parts()]
    total = sum(m.volume for m in meshes)
    union = trimesh.boolean.union(meshes) if len(meshes) > 1 else meshes[0]
    assert union.volume == pytest.approx(total, rel=rtol), spec.name


def test_ycb_compounds_do_not_overlap():
    compounds = [o for o in ycb_objects() if o.shape == "compound"]
    assert {"025_mug", "035_power_drill", "048_hammer", "043_phillips_screwdriver"} <= {o.name for o in compounds}
    for o in compounds:
        _assert_parts_do_not_overlap(o)


@pytest.mark.parametrize("which", ["ycb-proxy", "random"])
def test_objects_rest_still_in_mujoco(which):
    """Every proxy (and a sample of the random set), set at its stable rest pose, stays put for 1 s of
    MuJoCo physics: no tipping, no rolling."""
    from bgr.backends import make_backend

    from bgr.scene import SceneSpec

    objs = ycb_objects() if which == "ycb-proxy" else materialize(procedural.random_object(0, i)
                                                                   for i in range(0, 3000, 100))
    scene = SceneSpec(robot=None, objects=objs)
    n = len(objs)
    with make_backend("mujoco", scene, n, num_threads=1) as be:
        ids = np.arange(n)
        be.set_object(ids, ids, np.ones(n))
        top = np.asarray(scene.table.top_center)
        start = np.array([np.concatenate([top[:2], [top[2] + z], q]) for z, q in map(stable_rest_pose, objs)])
        be.set_object_pose(ids, start)
        be.step(np.zeros((n, 250, 0)), np.zeros((n, 250, 0)))
        pose, _ = be.object_state()
    drift = np.linalg.norm(pose[:, :3] - start[:, :3], axis=1)
    tilt = np.degrees(2 * np.arccos(np.clip(np.abs(np.sum(pose[:, 3:] * start[:, 3:], axis=1)), 0, 1)))
    # Near-round superquadrics rest on tiny facets (about 1 cm^2) whose neighbours are as low to within
    # 1e-8 m: MuJoCo's soft contact lets them rock onto one (measured 2.6 degrees on rnd0_2700 with fresh
    # meshes, 0.9 mm drift); they stay put, they do not roll away.
    max_tilt = 1.0 if which == "ycb-proxy" else 3.0
    assert drift.max() < 1e-3 and tilt.max() < max_tilt, (objs[int(np.argmax(tilt))].name, drift.max(), tilt.max())


def test_ycb_spherical_subset_is_near_spherical():
    objs = object_set("ycb-spherical")
    assert [o.name for o in objs] == list(SPHERICAL) and len(objs) == 10
    for o in objs:
        e = object_extent(o)
        assert e.max() / e.min() < 1.3 and e.max() < 0.12, o.name


# ------------------------------------------------------------------ random
@pytest.mark.slow
def test_random_set_is_large_reproducible_and_index_stable():
    objs = object_set("random")
    assert len(objs) >= 3000 and len({o.name for o in objs}) == len(objs)
    assert procedural.random_objects(40, seed=0) == objs[:40]       # object k does not depend on the count
    procedural.random_objects.cache_clear()
    for f in procedural.procedural_dir().glob("index_*.npy"):       # regenerate from scratch: same objects
        f.unlink()
    assert procedural.random_objects(300, seed=0) == objs[:300]
    other = procedural.random_objects(40, seed=1)
    assert [o.mass for o in other] != [o.mass for o in objs[:40]]
    kinds = {o.name.split("_", 2)[2] for o in objs}
    assert kinds == {"superquadric", "hull", "stack", "side", "handle", "bar"}
    assert not list(procedural.procedural_dir().glob("*.stl"))      # nothing written yet


def test_random_sample_sizes_masses_and_rest_measured_on_the_written_meshes():
    sample = tuple(procedural.random_object(0, i) for i in range(0, 3000, 50))   # 60 of the set, every family
    assert not any(p.exists() for o in sample if o.shape == "mesh" for p in [o.mesh_file])
    assert materialize(sample) == sample
    written = sorted(procedural.procedural_dir().glob("*.stl"))
    assert len(written) == sum(o.shape == "mesh" for o in sample)  # only the sample's meshes
    for o in sample:
        ext = object_extent(o)                  # meshes: from the STL's hull
        assert 0.03 <= ext.max() <= 0.12 and ext.min() >= 0.005, (o.name, ext)
        vol = float(trimesh.Trimesh(*convex_hull(o.mesh_file)).volume) if o.shape == "mesh" else object_volume(o)
        assert o.mass == pytest.approx(np.clip(procedural.DENSITY * vol, *procedural.MASS_RANGE), rel=1e-5), o.name
        assert 20.0 <= o.mass / vol <= 3000.0, o.name
        if o.shape == "mesh":   # laid on its stable face when generated: the canonical pose is a stable rest
            assert np.allclose(stable_rest_pose(o)[1], [1, 0, 0, 0]), o.name
        else:
            _assert_parts_do_not_overlap(o)
    # Deterministic, atomic rewrite: the same bytes again from the seed and index in the name.
    data = written[0].read_bytes()
    written[0].unlink()
    materialize(sample)
    assert written[0].read_bytes() == data


def test_materialize_errors_name_the_object_and_file(tmp_path):
    missing = ObjectSpec("ghost", "mesh", (1.0,), mesh_file=tmp_path / "ghost.stl")
    with pytest.raises(FileNotFoundError, match="ghost.stl"):
        materialize([missing])
    bad_key = procedural.mesh_path(0, 3).with_name(f"{procedural.VERSION}_s0_i3_0000000000.stl")
    with pytest.raises(ValueError, match="key does not match"):
        materialize([ObjectSpec("k", "mesh", (1.0,), mesh_file=bad_key)])


# ------------------------------------------------------------------ import
def _l_shape() -> trimesh.Trimesh:
    """An L, 2 cm thick: a 6 x 2 cm bar and a 2 x 4 cm bar on its end (footprint in a 6 x 6 cm square)."""
    a = trimesh.creation.box(extents=[0.06, 0.02, 0.02])
    a.apply_translation([0.03, 0.01, 0.01])
    b = trimesh.creation.box(extents=[0.02, 0.04, 0.02])
    b.apply_translation([0.01, 0.04, 0.01])
    return trimesh.boolean.union([a, b])


L_VOLUME = 0.06 * 0.02 * 0.02 + 0.02 * 0.04 * 0.02     # 4.0e-5 m^3
L_OUTLINE = np.array([(0, 0), (0.06, 0), (0.06, 0.02), (0.02, 0.02), (0.02, 0.06), (0, 0.06)])


def _write_folder(root):
    src = root / "src"
    (src / "mugs").mkdir(parents=True)
    trimesh.creation.box(extents=[0.04, 0.04, 0.04]).export(src / "cube.obj")
    trimesh.creation.cylinder(radius=0.02, height=0.06, sections=64).export(src / "can.stl")
    l_mesh = _l_shape()
    l_mesh.apply_scale(2.0)                          # the URDF scales it back by 0.5
    l_mesh.export(src / "mugs" / "ell.obj")
    (src / "mugs" / "ell.urdf").write_text("""<robot name="ell"><link name="body">
      <contact><lateral_friction value="0.7"/></contact>
      <inertial><mass value="0.123"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
      <visual><geometry><mesh filename="ell.obj" scale="0.5 0.5 0.5"/></geometry>
        <material name="m"><color rgba="0.1 0.2 0.3 1"/></material></visual>
      <collision><origin xyz="0.1 0 0" rpy="0 0 0.5"/><geometry><mesh filename="ell.obj" scale="0.5 0.5 0.5"/></geometry>
      </collision></link></robot>""")
    (src / "block.urdf").write_text("""<robot name="block"><link name="b">
      <collision><geometry><box size="0.02 0.03 0.05"/></geometry></collision>
      <collision><origin xyz="0 0 0.045"/><geometry><sphere radius="0.02"/></geometry></collision>
      </link></robot>""")
    return src


def test_import_folder_volumes_masses_and_urdf_fields(tmp_path):
    src = _write_folder(tmp_path)
    specs = {o.name: o for o in import_folder(src, tmp_path / "out", ImportOptions(density=800.0))}
    assert set(specs) == {"cube", "can", "ell", "block"}          # ell.obj is the URDF's, not an object of its own
    cube, can, ell, block = specs["cube"], specs["can"], specs["ell"], specs["block"]
    assert all(o.shape == "compound" for o in specs.values())
    assert len(cube.parts) == 1 and object_volume(cube) == pytest.approx(0.04**3, rel=1e-5)
    assert cube.mass == pytest.approx(800.0 * 0.04**3, rel=1e-5)
    prism = 64 / 2 * 0.02**2 * np.sin(2 * np.pi / 64) * 0.06      # a 64-gon prism, closed form
    assert object_volume(can) == pytest.approx(prism, rel=1e-4) and can.mass == pytest.approx(800.0 * prism, rel=1e-4)
    # URDF: its mass and friction and colour; the concave L split into convex parts close to its true volume.
    assert ell.mass == 0.123 and ell.friction == 0.7 and ell.rgba == (0.1, 0.2, 0.3, 1.0)
    assert len(ell.parts) >= 2 and object_volume(ell) == pytest.approx(L_VOLUME, rel=0.02)
    e = object_extent(ell)                      # the L's outline turned 0.5 rad about z (the collision origin)
    c, s = np.cos(0.5), np.sin(0.5)
    corners = L_OUTLINE @ np.array([[c, s], [-s, c]])
    np.testing.assert_allclose(e[:2], corners.max(0) - corners.min(0), rtol=0.02)
    assert e[2] == pytest.approx(0.02, rel=1e-4)
    # Primitive URDF geometry: exact volumes, density times volume without a URDF mass.
    v_block = 0.02 * 0.03 * 0.05 + 4 / 3 * np.pi * 0.02**3
    assert object_volume(block) == pytest.approx(v_block, rel=1e-9) and block.mass == pytest.approx(800 * v_block)
    # The manifest loads the same objects without the sources.
    assert object_set(tmp_path / "out") == tuple(specs[n] for n in ("block", "can", "cube", "ell"))


def test_import_without_decomposition_is_the_convex_hull(tmp_path):
    src = _write_folder(tmp_path)
    ell = {o.name: o for o in import_folder(src, opts=ImportOptions(decompose=False))}["ell"]
    pts = np.array([[x, y, z] for x, y in L_OUTLINE for z in (0, 0.02)])
    assert len(ell.parts) == 1 and object_volume(ell) == pytest.approx(ConvexHull(pts).volume, rel=1e-5)


def test_import_is_cached_by_content(tmp_path, monkeypatch):
    src = _write_folder(tmp_path)
    first = object_set(src)                    # a source folder: imported into the default cache
    monkeypatch.setattr(importer, "_decompose", lambda *a, **k: (_ for _ in ()).throw(AssertionError("recomputed")))
    assert object_set(src) == first            # from the cache: nothing decomposed again
    trimesh.creation.box(extents=[0.05, 0.04, 0.04]).export(src / "cube.obj")     # new content: new key
    with pytest.raises(AssertionError, match="recomputed"):
        object_set(src)


def test_coacd_failure_falls_back_to_one_hull_with_a_warning(tmp_path, monkeypatch):
    pytest.importorskip("coacd")
    src = tmp_path / "src"
    src.mkdir()
    _l_shape().export(src / "ell.stl")

    def boom(*a, **k):
        raise RuntimeError("synthetic failure")

    monkeypatch.setattr(importer, "run_isolated", boom)      # what run_isolated raises for a failure in the child
    with pytest.warns(UserWarning, match=r"ell\.stl: coacd failed .*synthetic failure.*one convex hull"):
        (ell,) = import_folder(src)
    assert len(ell.parts) == 1 and object_volume(ell) > 1.2 * L_VOLUME      # the hull fills the L's corner


def _crash(conn):
    os.kill(os.getpid(), signal.SIGSEGV)          # what CoACD's C++ did on some random_urdfs blobs


def _answer(x, conn):
    conn.send(x * 2)


def _hang(conn):
    time.sleep(60)                                 # what CoACD did for over an hour on a few blobs


def test_a_crash_in_the_decomposer_process_is_an_error_naming_the_signal_not_the_end_of_bgr():
    assert importer.run_isolated(_answer, 21) == 42
    with pytest.raises(RuntimeError, match=r"killed by signal 11 \(SIGSEGV\)"):
        importer.run_isolated(_crash)
    t0 = time.monotonic()
    with pytest.raises(RuntimeError, match=r"ran past 0.5 s and was stopped"):
        importer.run_isolated(_hang, timeout_s=0.5)
    assert time.monotonic() - t0 < 30


@pytest.mark.parametrize("name, content, problem", [
    ("junk.obj", "this is not a mesh\n", r"junk\.obj: no triangles read"),
    ("cut.stl", "\0" * 80 + "\x10\x00\x00\x00" + "\x01" * 30, r"cut\.stl: no triangles read"),   # truncated binary
    ("flat.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\n", r"flat\.obj: zero volume"),
    ("bad.urdf", "<robot><link name='a'>", r"bad\.urdf: not valid XML"),
    ("empty.urdf", "<robot name='e'><link name='a'><inertial><mass value='1'/></inertial></link></robot>",
     r"empty\.urdf: no mesh or primitive geometry"),
    ("lost.urdf", ("<robot name='l'><link name='a'><collision><geometry><mesh filename='nowhere.obj'/></geometry>"
                   "</collision></link></robot>"), r"lost\.urdf: link 'a' collision 0: mesh 'nowhere.obj' not found"),
    ("heavy.urdf", ("<robot name='h'><link name='a'><inertial><mass value='-2'/></inertial><collision><geometry>"
                    "<box size='0.1 0.1 0.1'/></geometry></collision></link></robot>"), r"heavy\.urdf: mass -2.0 must be > 0"),
    ("two.urdf", ("<robot name='t'><link name='a'><collision><geometry><sphere radius='0.1'/></geometry></collision>"
                  "</link><link name='b'><visual><geometry><sphere radius='0.1'/></geometry></visual></link></robot>"),
     r"two\.urdf: geometry in 2 links \(a, b\)"),
])
def test_bad_files_give_errors_naming_the_file(tmp_path, name, content, problem):
    src = tmp_path / "src"
    src.mkdir()
    (src / name).write_bytes(content.encode("latin-1"))
    with pytest.raises(ObjectImportError, match=problem):
        import_folder(src)


def test_cli_import_and_list(tmp_path, capsys):
    from bgr.cli import main

    src = _write_folder(tmp_path)
    assert main(["objects", "import", str(src), "--out", str(tmp_path / "out"), "--no-decompose"]) == 0
    assert json.loads((tmp_path / "out" / "objects.json").read_text())["objects"][0]["name"] == "block"
    assert main(["objects", "list", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert all(n in out for n in ("cube", "can", "ell", "block")) and "4 objects" in out
    assert main(["objects", "list", "ycb-proxy", "--limit", "3"]) == 0
    assert "005_tomato_soup_can" not in capsys.readouterr().out.split("...")[0]
    (src / "junk.stl").write_text("nonsense")
    assert main(["objects", "import", str(src), "--no-decompose"]) == 2
    assert re.search(r"junk\.stl", capsys.readouterr().err)


def test_import_pybullet_random_urdf(tmp_path):
    """A real file: pybullet_data's random_urdfs/000 (a watertight blob, 0.1 kg, scale 0.015)."""
    pybullet_data = pytest.importorskip("pybullet_data")
    pytest.importorskip("coacd")
    import shutil
    from pathlib import Path

    shutil.copytree(Path(pybullet_data.getDataPath()) / "random_urdfs" / "000", tmp_path / "src" / "000")
    (blob,) = import_folder(tmp_path / "src")
    mesh = trimesh.load(tmp_path / "src" / "000" / "000.obj", force="mesh")
    assert mesh.is_watertight and blob.mass == 0.1 and len(blob.parts) >= 2
    assert object_volume(blob) == pytest.approx(mesh.volume * 0.015**3, rel=0.02)


# ------------------------------------------------------------------ in an env
@pytest.mark.slow
def test_grasp_lift_env_runs_ycb_proxy_and_random_objects():
    import torch

    from bgr.envs.grasp_lift import GraspLiftEnv

    ycb = {o.name: o for o in ycb_objects()}
    objs = materialize((ycb["005_tomato_soup_can"], ycb["025_mug"], ycb["013_apple"], ycb["043_phillips_screwdriver"])
                       + procedural.random_objects(3000)[:4])
    env = GraspLiftEnv("mujoco", objects=objs, num_envs=8, seed=0, num_threads=1, object_sequence=np.arange(8))
    try:
        env.set_seed(0)
        torch.manual_seed(0)
        td = env.rollout(6, break_when_any_done=False)
        assert sorted(env.object_index.tolist()) == list(range(8))        # every object in a world
        assert torch.isfinite(td["next", "critic_observation"]).all()
        assert not bool(td["next", "physics_fault"].any())
        pose, _ = env.backend.object_state()
        assert np.all(pose[:, 2] > env.table_z - 0.01)                      # all still on (not through) the table
    finally:
        env.close()


def test_import_folder_leaves_out_the_sources_it_is_told_to(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    trimesh.creation.box(extents=[0.05, 0.04, 0.03]).export(src / "a.obj")
    (src / "bad.obj").write_text("v nan nan nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")       # random_urdfs/168's kind
    with pytest.raises(ObjectImportError, match=r"bad\.obj"):
        import_folder(src, out=tmp_path / "cache")
    (a,) = import_folder(src, out=tmp_path / "cache", exclude=("bad.obj",))
    assert a.name == "a"
