import json

import imageio.v3 as iio
import numpy as np
import pytest
import trimesh

from data_synthetic.pyrender_masks import iou, render_color, render_mask
from fitting.silhouettes import camera_from_description, masks_from_photos, photo_to_mask, write_manifest, write_mask
from fitting import load_manifest, orbit_cameras
from wither_jax._errors import WitherInputError


def _fruit():
    m = trimesh.creation.icosphere(subdivisions=4, radius=0.5)
    m.apply_scale([1.0, 1.25, 0.95])  # a pear-ish ellipsoid
    rng = np.random.default_rng(1)
    base = np.array([200, 60, 30]) + rng.normal(0, 1, (len(m.vertices), 1)) * [15, 25, 10]
    spots = rng.random(len(m.vertices)) < 0.1  # yellow-green speckles
    base[spots] = [190, 170, 60]
    m.visual.vertex_colors = np.c_[np.clip(base, 0, 255), np.full(len(m.vertices), 255)].astype(np.uint8)
    return m


def _backdrop():
    # A textured grey-blue board behind the fruit (a subdivided plane with per-vertex jitter).
    g = trimesh.creation.box(extents=[6.0, 6.0, 0.01])
    g = g.subdivide().subdivide().subdivide().subdivide()
    rng = np.random.default_rng(2)
    col = np.array([150, 160, 175]) + rng.normal(0, 8, (len(g.vertices), 1))
    g.visual.vertex_colors = np.c_[np.clip(col, 0, 255), np.full(len(g.vertices), 255)].astype(np.uint8)
    return g


def _photo(cam, rng):
    fruit = _fruit()
    back = _backdrop()
    # Put the board 1.5 behind the origin, facing the camera.
    pose = np.asarray(cam.pose).copy()
    pose[:3, 3] = -1.5 * pose[:3, 2]
    rgb, _ = render_color([(fruit, np.eye(4)), (back, pose)], cam, bg_color=(0.6, 0.62, 0.68))
    noisy = rgb.astype(float) + rng.normal(0, 6.0, rgb.shape)
    return np.clip(noisy, 0, 255).astype(np.uint8), render_mask(fruit, cam)


@pytest.mark.parametrize("method", ["auto", "color", "otsu"])
def test_photo_to_mask_matches_pyrender(method):
    rng = np.random.default_rng(0)
    for cam in orbit_cameras(2, 3.2, 15.0, 0.7, 160, 120):
        photo, ref = _photo(cam, rng)
        mask = photo_to_mask(photo, method=method)
        assert mask.dtype == bool and mask.shape == ref.shape
        assert iou(mask, ref) >= 0.95, (method, cam.name, iou(mask, ref))


def test_photo_to_mask_bad_inputs():
    with pytest.raises(WitherInputError):
        photo_to_mask(np.zeros((10, 10, 5), np.uint8))
    with pytest.raises(WitherInputError):
        photo_to_mask(np.zeros((20, 20, 3)), method="magic")
    with pytest.raises(WitherInputError):
        photo_to_mask(np.full((20, 20, 3), 2.0))
    with pytest.raises(WitherInputError):
        photo_to_mask(np.zeros((20, 20, 3), np.uint8))  # nothing there


def test_masks_from_photos_and_manifest_round_trip(tmp_path):
    rng = np.random.default_rng(3)
    cams = orbit_cameras(3, 3.2, 15.0, 0.7, 96, 72)
    paths, refs = [], []
    for i, cam in enumerate(cams):
        photo, ref = _photo(cam, rng)
        paths.append(tmp_path / f"photo_{i}.png")
        iio.imwrite(paths[-1], photo)
        refs.append(ref)
    desc = {"turntable": 3, "distance": 3.2, "elevation_deg": 15.0, "yfov": 0.7}
    manifest = masks_from_photos(paths, tmp_path / "out", desc, times_s=[0.0, 0.0, 0.0])
    cameras, obs = load_manifest(manifest)
    assert sorted(cameras) == [c.name for c in cams]
    for c in cams:
        np.testing.assert_allclose(np.asarray(cameras[c.name].pose), np.asarray(c.pose), atol=1e-12)
        assert cameras[c.name].width == 96 and cameras[c.name].height == 72
    assert [o.camera for o in obs] == [c.name for c in cams]
    for o, ref in zip(obs, refs):
        assert iou(o.mask, ref) >= 0.9  # small images: the boundary weighs more
    # Rewrite what was read: identical document.
    again = tmp_path / "out" / "again.json"
    write_manifest(again, cameras, obs)
    assert json.loads(again.read_text()) == json.loads(manifest.read_text())
    # Per-view description.
    views = {"yfov": 0.7, "distance": 3.2, "views": [{"elevation_deg": 15.0, "azimuth_deg": 120.0 * i} for i in range(3)]}
    _, obs2 = load_manifest(masks_from_photos(paths, tmp_path / "out2", views))
    assert all(np.array_equal(a.mask, b.mask) for a, b in zip(obs, obs2))


def _good(tmp_path):
    cam = camera_from_description(2.0, 0.0, 0.0, 0.6, 8, 6, name="front")
    write_mask(tmp_path / "m.png", np.eye(6, 8, dtype=bool))
    write_manifest(tmp_path / "manifest.json", [cam], [{"time_s": 1.5, "camera": "front", "mask": "m.png"}])
    return json.loads((tmp_path / "manifest.json").read_text())


def _bad_docs():
    def edit(f):
        return f
    return {
        "no observations": edit(lambda d: d.pop("observations")),
        "empty cameras": edit(lambda d: d.update(cameras=[])),
        "camera lacks pose": edit(lambda d: d["cameras"][0].pop("pose")),
        "bad pose": edit(lambda d: d["cameras"][0].update(pose=[[1, 0], [0, 1]])),
        "bad width": edit(lambda d: d["cameras"][0].update(width=-3)),
        "bad yfov": edit(lambda d: d["cameras"][0].update(yfov="wide")),
        "duplicate camera": edit(lambda d: d["cameras"].append(dict(d["cameras"][0]))),
        "unknown camera": edit(lambda d: d["observations"][0].update(camera="back")),
        "negative time": edit(lambda d: d["observations"][0].update(time_s=-1.0)),
        "time not a number": edit(lambda d: d["observations"][0].update(time_s="noon")),
        "missing mask": edit(lambda d: d["observations"][0].update(mask="nope.png")),
        "wrong size": edit(lambda d: d["cameras"][0].update(width=9)),
        "observation lacks mask": edit(lambda d: d["observations"][0].pop("mask")),
    }


@pytest.mark.parametrize("case", sorted(_bad_docs()))
def test_bad_manifest(tmp_path, case):
    doc = _good(tmp_path)
    cameras, obs = load_manifest(tmp_path / "manifest.json")
    assert obs[0].time_s == 1.5 and obs[0].mask.shape == (6, 8) and obs[0].mask.sum() == 6
    _bad_docs()[case](doc)
    (tmp_path / "bad.json").write_text(json.dumps(doc))
    with pytest.raises(WitherInputError):
        load_manifest(tmp_path / "bad.json")


def test_bad_manifest_files(tmp_path):
    _good(tmp_path)
    (tmp_path / "junk.json").write_text("{not json")
    with pytest.raises(WitherInputError):
        load_manifest(tmp_path / "junk.json")
    (tmp_path / "list.json").write_text("[]")
    with pytest.raises(WitherInputError):
        load_manifest(tmp_path / "list.json")
    with pytest.raises(WitherInputError):
        load_manifest(tmp_path / "missing.json")
    (tmp_path / "notpng.png").write_text("hello")
    doc = json.loads((tmp_path / "manifest.json").read_text())
    doc["observations"][0]["mask"] = "notpng.png"
    (tmp_path / "bad.json").write_text(json.dumps(doc))
    with pytest.raises(WitherInputError):
        load_manifest(tmp_path / "bad.json")
    cam = camera_from_description(2.0, 0.0, 0.0, 0.6, 8, 6, name="front")
    with pytest.raises(WitherInputError):
        write_manifest(tmp_path / "w.json", [cam], [{"time_s": -1.0, "camera": "front", "mask": "m.png"}])
    with pytest.raises(WitherInputError):
        write_manifest(tmp_path / "w.json", [cam], [{"time_s": 0.0, "camera": "side", "mask": "m.png"}])
    assert not (tmp_path / "w.json").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_wither_masks_cli_writes_a_manifest_and_refuses_bad_input(tmp_path, capsys):
    import imageio.v3 as iio

    from wither_cli import main

    rng = np.random.default_rng(0)
    photos = []
    for i in range(2):
        img = np.full((48, 64, 3), 200, np.uint8) + rng.integers(0, 8, (48, 64, 3), dtype=np.uint8)
        yy, xx = np.mgrid[:48, :64]
        img[(yy - 24) ** 2 + (xx - 32) ** 2 < (12 - i) ** 2] = (180, 30, 20)
        photos.append(tmp_path / f"p{i}.png")
        iio.imwrite(photos[-1], img)
    out = tmp_path / "m"
    assert main(["masks", *map(str, photos), "--out", str(out), "--distance", "0.3", "--yfov", "30", "--times", "0,5"]) == 0
    cameras, observations = load_manifest(out / "manifest.json")
    assert len(observations) == 2 and observations[1].time_s == 5 * 86400.0
    assert abs(observations[0].mask.sum() - np.pi * 12**2) / (np.pi * 12**2) < 0.15
    assert main(["masks", *map(str, photos), "--out", str(tmp_path / "n"), "--distance", "0.3", "--yfov", "30", "--times", "5,0"]) == 2
    assert "non-decreasing" in capsys.readouterr().err
    assert main(["masks", str(tmp_path / "missing.png"), "--out", str(tmp_path / "n"), "--distance", "0.3", "--yfov", "30"]) == 2
    assert not (tmp_path / "n").exists()
