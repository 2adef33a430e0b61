import re

import numpy as np
import pytest
import yaml

from monobino.errors import MonobinoError
from monobino.rig import TEMPLATE, Rig, load_rig, preset, rectification, rig_from_dict, rig_to_dict, save_rig


def test_presets_match_the_paper():
    full, half = preset("full"), preset("half")
    assert full.image_size == (1280, 960) and half.image_size == (640, 480)
    assert full.rgb.fx == pytest.approx(1066.67, abs=0.01)
    assert half.rgb.fx == pytest.approx(533.33, abs=0.01) and half.rgb.cx == 319.5
    assert full.stereo_baseline_m == pytest.approx(0.09414)
    assert full.msl_baseline_m == pytest.approx(0.063)
    assert full.reference_distance_m == 0.8
    assert full.msl_shift_sign == 1 and full.is_rectified


def test_yaml_round_trip(tmp_path):
    rig = preset("half")
    save_rig(rig, tmp_path / "rig.yaml")
    back = load_rig(tmp_path / "rig.yaml")
    assert rig_to_dict(back) == rig_to_dict(rig)
    np.testing.assert_allclose(back.T_rgb_from_ir @ rig.T_ir_from_rgb, np.eye(4), atol=1e-12)


def test_template_is_a_valid_rig(tmp_path):
    (tmp_path / "t.yaml").write_text(TEMPLATE)
    rig = load_rig(tmp_path / "t.yaml")
    assert rig.image_size == (1280, 960) and rig.msl_shift_sign == 1


def _base():
    return yaml.safe_load(TEMPLATE)


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda d: d.pop("reference_distance_m"), "reference_distance_m': missing"),
        (lambda d: d["rgb"].pop("fx"), "rgb.fx': missing"),
        (lambda d: d["ir"].__setitem__("fy", float("nan")), "ir.fy': is nan"),
        (lambda d: d["rgb"].__setitem__("fx", -5), "rgb.fx': must be positive"),
        (lambda d: d["rgb"].__setitem__("fx", 0), "rgb.fx': must be positive"),
        (lambda d: d.__setitem__("image_size", [640]), "image_size"),
        (lambda d: d.__setitem__("T_ir_from_rgb", [[1, 0], [0, 1]]), "T_ir_from_rgb': expected a 4x4"),
        (lambda d: d["T_ir_from_rgb"][0].__setitem__(0, 2.0), "not a rotation"),
        (lambda d: d["T_projector_from_ir"][2].__setitem__(3, 0.05), "offset along the IR camera's x axis"),
        (lambda d: d["rgb"].__setitem__("dist", [0, 0]), "rgb.dist"),
    ],
)
def test_rejections_name_the_field(mutate, message, tmp_path):
    d = _base()
    mutate(d)
    p = tmp_path / "rig.yaml"
    p.write_text(yaml.safe_dump(d))
    with pytest.raises(MonobinoError, match=message.replace("'", ".").replace("(", r"\(")) as e:
        load_rig(p)
    assert str(p) in str(e.value)


def test_malformed_and_missing_files(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("image_size: [1280, 960\nrgb: {")
    with pytest.raises(MonobinoError, match="malformed YAML"):
        load_rig(p)
    with pytest.raises(MonobinoError, match="not found"):
        load_rig(tmp_path / "nope.yaml")


def _rig_text_with(field: str, spelling: str) -> str:
    """The template's rig as YAML text with ``spelling`` written verbatim as ``field`` (``rgb.dist[1]``)."""
    d = _base()
    d.setdefault("projector", {})
    *path, last = _keys(field)
    node = d
    for key in path:
        node = node[int(key)] if isinstance(node, list) else node[key]
    node[int(last) if isinstance(node, list) else last] = "@@"
    return yaml.safe_dump(d, sort_keys=False).replace("'@@'", spelling)


def _keys(field: str) -> list[str]:
    return re.findall(r"[^.\[\]]+", field)


def _field(d: dict, field: str):
    for key in _keys(field):
        d = d[int(key)] if isinstance(d, list) else d[key]
    return d


@pytest.mark.parametrize(
    "field, spelling, value",
    [
        ("rgb.dist[0]", "1e-3", 1e-3),
        ("rgb.dist[1]", "-2.5E-4", -2.5e-4),
        ("projector.n_dots", "1E5", 100000),
        ("rgb.cx", ".5", 0.5),
        ("rgb.cx", "-2.", -2.0),
        ("rgb.fx", "+1.5e+3", 1500.0),
        ("ir.fy", "1.0e3", 1000.0),
        ("projector.power", "6.02E23", 6.02e23),
        ("reference_distance_m", "8e-1", 0.8),
        ("T_ir_from_rgb[0][3]", "-9.414e-2", -0.09414),
    ],
)
def test_numbers_in_yaml_1_2_spelling_load_as_floats(field, spelling, value, tmp_path):
    # PyYAML's safe loader (YAML 1.1) reads 1e-3 and 6.02E23 as strings; a rig file reads them as YAML 1.2 does.
    p = tmp_path / "rig.yaml"
    p.write_text(_rig_text_with(field, spelling))
    assert spelling in p.read_text()
    rig = load_rig(p)
    assert _field(rig_to_dict(rig), field) == pytest.approx(value, rel=1e-12)
    save_rig(rig, tmp_path / "again.yaml")
    assert rig_to_dict(load_rig(tmp_path / "again.yaml")) == rig_to_dict(rig)


def test_integers_stay_integers_and_floats_need_a_dot_or_an_exponent(tmp_path):
    from monobino.rig.rigfile import load_yaml

    p = tmp_path / "numbers.yaml"
    p.write_text("a: 10\nb: -3\nc: 1e3\nd: 10.\ne: 0x1f\nf: 1_000\ng: .5E-1\nh: 1e\ni: e5\nj: true\n")
    got = load_yaml(p)
    assert got == {"a": 10, "b": -3, "c": 1000.0, "d": 10.0, "e": 31, "f": 1000, "g": 0.05, "h": "1e", "i": "e5",
                   "j": True}
    assert [type(got[k]) for k in "abcdef"] == [int, int, float, float, int, int]


@pytest.mark.parametrize("spelling", [".nan", ".NaN", "nan", ".inf", "-.inf", "+.Inf", "inf", "1e999"])
@pytest.mark.parametrize("field", ["rgb.fx", "ir.dist[2]", "reference_distance_m"])
def test_nan_and_inf_are_refused_naming_the_field(field, spelling, tmp_path):
    p = tmp_path / "rig.yaml"
    p.write_text(_rig_text_with(field, spelling))
    with pytest.raises(MonobinoError, match=r"(must be finite|expected a number)") as e:
        load_rig(p)
    assert f"{p}: field '{field}'" in str(e.value)


@pytest.mark.parametrize("spelling", ["1e", "e5", "1e5e", "1.2.3", "1e-", "--1.0", "'1e-3'"])
def test_numbers_that_are_not_numbers_are_refused(spelling, tmp_path):
    p = tmp_path / "rig.yaml"
    p.write_text(_rig_text_with("rgb.cx", spelling))
    with pytest.raises(MonobinoError, match=rf"{p}: field 'rgb.cx': expected a number, got"):
        load_rig(p)


def test_a_huge_focal_length_is_a_number_out_of_range(tmp_path):
    p = tmp_path / "rig.yaml"
    p.write_text(_rig_text_with("rgb.fx", "1.0e12"))
    with pytest.raises(MonobinoError, match=r"field 'rgb.fx': 1e\+12 px is outside the physical range"):
        load_rig(p)


def _rotated_rig(ir_left: bool = False, distortion: bool = True) -> Rig:
    base = preset("half")
    a = np.deg2rad(2.0)
    R = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = [0.094 if ir_left else -0.094, 0.002, 0.001]
    d = rig_to_dict(base)
    d["T_ir_from_rgb"] = T.tolist()
    d["ir"]["fx"] = d["ir"]["fy"] = 540.0
    if distortion:
        d["rgb"]["dist"] = [0.05, -0.01, 0, 0, 0]
    if ir_left:  # the projector between the cameras: right of the IR camera
        d["T_projector_from_ir"][0][3] = -0.063
    return rig_from_dict(d)


@pytest.mark.parametrize("ir_left", [False, True])
def test_rectification_puts_matches_on_one_row_with_positive_disparity(ir_left):
    import cv2

    rig = _rotated_rig(ir_left)
    rect = rectification(rig)
    assert not rect.identity and rect.mirrored == ir_left
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(-0.5, 0.5, 50), rng.uniform(-0.4, 0.4, 50), rng.uniform(0.8, 3, 50)])
    uv_l, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), rig.rgb.K, rig.rgb.D)
    T = rig.T_ir_from_rgb
    uv_r, _ = cv2.projectPoints(pts, cv2.Rodrigues(T[:3, :3])[0], T[:3, 3], rig.ir.K, rig.ir.D)
    P = rect.K
    l = cv2.undistortPoints(uv_l, rig.rgb.K, rig.rgb.D, R=rect.R_rect_from_rgb, P=P).reshape(-1, 2)
    r = cv2.undistortPoints(uv_r, rig.ir.K, rig.ir.D, R=rect.R_rect_from_ir, P=P).reshape(-1, 2)
    np.testing.assert_allclose(l[:, 1], r[:, 1], atol=0.05)
    z_rect = (pts @ rect.R_rect_from_rgb.T)[:, 2]
    # d = x_left - x_right >= 0 in both layouts (the IR-left pair is mirrored).
    np.testing.assert_allclose(l[:, 0] - r[:, 0], rect.focal_px * rect.baseline_m / z_rect, rtol=2e-3)
    # The rectified images are sampled where the points project: the maps agree with K.
    mx, my = rect.rgb_maps
    iu, iv = np.rint(l[:, 0]).astype(int), np.rint(l[:, 1]).astype(int)
    ok = (iu >= 0) & (iu < rect.size[0]) & (iv >= 0) & (iv < rect.size[1])
    np.testing.assert_allclose(mx[iv[ok], iu[ok]], uv_l[ok, 0, 0], atol=0.8)


def test_an_ir_left_rectified_rig_is_mirrored_without_resampling():
    d = rig_to_dict(preset("half"))
    d["T_ir_from_rgb"][0][3] = 0.09414
    d["T_projector_from_ir"][0][3] = -0.063
    rect = rectification(rig_from_dict(d))
    assert rect.mirrored and rect.focal_px == preset("half").rgb.fx and rect.baseline_m == pytest.approx(0.09414)
    img = np.arange(12, dtype=np.float32).reshape(3, 4)
    img = np.pad(img, ((0, 477), (0, 636)))
    np.testing.assert_array_equal(rect.rectify_rgb(img), img[:, ::-1])
    np.testing.assert_array_equal(rect.to_original_rgb(rect.rectify_rgb(img)), img)


@pytest.mark.parametrize("ir_left", [False, True])
def test_maps_back_to_original_rgb_pixels_and_depth(ir_left):
    import cv2

    rig = _rotated_rig(ir_left)
    rect = rectification(rig)
    wr, hr = rect.size
    w, h = rig.rgb.size
    # The rectified grid keeps the RGB focal length and holds the whole image: nothing is cropped.
    assert rect.focal_px == rig.rgb.fx and rect.rgb_size == (w, h)
    u, _ = np.meshgrid(np.arange(wr, dtype=np.float32), np.arange(hr, dtype=np.float32))
    back = rect.to_original_rgb(u)
    # The rectified column of an original pixel is what the back map says it is, for every pixel.
    ok = np.isfinite(back)
    assert ok.all()
    np.testing.assert_allclose(back[ok], np.rint(rect.back_maps[0][ok]), atol=0.51)
    # A plane at z = 2 m in the rectified frame, seen from the original RGB camera: each original
    # pixel's ray meets it at the depth that the 3-D geometry gives.
    depth = rect.depth_to_original_rgb(np.full((hr, wr), 2.0, np.float32))
    uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    xy = cv2.undistortPoints(np.stack([uu.ravel(), vv.ravel()], -1)[:, None], rig.rgb.K, rig.rgb.D).reshape(h, w, 2)
    rays = np.dstack([xy, np.ones((h, w))])
    expected = 2.0 / (rays @ rect.R_rect_from_rgb[2])
    ok = np.isfinite(depth)
    np.testing.assert_allclose(depth[ok], expected[ok], rtol=1e-4)
    assert np.nanstd(depth) > 1e-3  # the plane is tilted in the original frame: the test can tell
