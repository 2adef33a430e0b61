"""One interface over stereo datasets: a list of samples, each a rectified pair with GT disparity."""

from __future__ import annotations

import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Iterator

import numpy as np

from monobino.errors import MonobinoError
from monobino.io.images import read_image, read_pfm, read_stored


@dataclass(frozen=True)
class StereoCalibration:
    """Rectified-pair geometry where a dataset provides it: ``depth = baseline_m * focal_px / (d + doffs_px)``;
    ``num_disparities``: the search range the dataset declares for the pair, pixels (None: none)."""

    focal_px: float
    baseline_m: float
    doffs_px: float = 0.0
    num_disparities: int | None = None


@dataclass(eq=False)
class StereoSample:
    """One rectified pair.

    ``left`` (H, W, 3) and ``right`` (H, W, 3) or (H, W) float32 in [0, 1]; ``disparity`` (H, W) float32
    GT of the left view in pixels, ``d = x_left - x_right``, NaN = unknown (``valid`` is its mask);
    ``num_disparities``: the disparity search range for the pair, pixels, from the calibration
    where the dataset declares one, else the reader's default (never from the GT).
    """

    left: np.ndarray
    right: np.ndarray
    disparity: np.ndarray | None
    calibration: StereoCalibration | None = None
    name: str = ""
    num_disparities: int = 192

    @property
    def valid(self) -> np.ndarray:
        """(H, W) bool, where the GT disparity is known."""
        return np.isfinite(self.disparity)


@dataclass(frozen=True)
class SampleFiles:
    """Where one sample's files are. ``name`` is unique in its dataset: the left image's path
    relative to the dataset root, without its suffix (e.g. ``trainingQ/Art/im0``)."""

    left: Path
    right: Path
    disparity: Path | None
    extra: tuple[Path, ...] = ()
    name: str = ""


class StereoDataset:
    """A dataset: ``files`` found at construction, each read on demand by :meth:`load`.

    Subclasses implement ``_find(root)`` and ``_disparity(files)`` (and ``_calibration`` where the
    dataset has one).
    """

    kind = ""
    num_disparities = 192
    """Search range used when a pair's calibration declares none, pixels (192: the usual range for
    KITTI and SceneFlow)."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        if not self.root.is_dir():
            raise MonobinoError(f"{self.root}: {self.kind} dataset folder does not exist")
        self.files = sorted((replace(f, name=f.left.relative_to(self.root).with_suffix("").as_posix())
                             for f in self._find(self.root)), key=lambda f: f.name)
        if not self.files:
            raise MonobinoError(f"{self.root}: no {self.kind} samples found (is this the dataset's root?)")

    def __len__(self) -> int:
        return len(self.files)

    def _find(self, root: Path) -> list[SampleFiles]:
        raise NotImplementedError

    def _disparity(self, f: SampleFiles) -> np.ndarray:
        raise NotImplementedError

    def _calibration(self, f: SampleFiles) -> StereoCalibration | None:
        return None

    def load(self, i: int) -> StereoSample:
        """Read sample ``i``.

        Raises:
            MonobinoError: a file is missing or malformed, or the GT's size differs from the image's.
        """
        f = self.files[i]
        left = _colour(read_image(f.left))
        right = read_image(f.right)
        if right.shape[:2] != left.shape[:2]:
            raise MonobinoError(f"{f.right}: size {right.shape[1]}x{right.shape[0]} differs from {f.left} "
                                f"{left.shape[1]}x{left.shape[0]}")
        disp = None
        if f.disparity is not None:
            disp = self._disparity(f)
            if disp.shape != left.shape[:2]:
                raise MonobinoError(f"{f.disparity}: GT size {disp.shape[1]}x{disp.shape[0]} differs from "
                                    f"{f.left} {left.shape[1]}x{left.shape[0]}")
        calib = self._calibration(f)
        return StereoSample(left, right, disp, calib, f.name, self._search_range(f, calib))

    def inputs(self, i: int) -> list[Path]:
        """The files :meth:`load` may read for sample ``i`` (some perhaps absent): what its results
        depend on."""
        f = self.files[i]
        return [p for p in (f.left, f.right, f.disparity, *f.extra) if p is not None]

    def _search_range(self, f: SampleFiles, calibration: StereoCalibration | None) -> int:
        if calibration is not None and calibration.num_disparities:
            return calibration.num_disparities
        return self.num_disparities

    def samples(self, report=None) -> Iterator[StereoSample]:
        """Every readable sample in order; a broken one is reported (one line naming its file, by
        default on stderr) and skipped, so one bad file does not stop a whole dataset."""
        return self.samples_at(range(len(self)), report)

    def samples_at(self, indices, report=None) -> Iterator[StereoSample]:
        """The readable samples among ``indices``, broken ones reported and skipped (see :meth:`samples`)."""
        for i in indices:
            try:
                yield self.load(i)
            except MonobinoError as e:
                (report or _stderr)(f"monobino: skipping {self.files[i].name}: {e}")


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr)


def _colour(img: np.ndarray) -> np.ndarray:
    return np.repeat(img[..., None], 3, axis=2) if img.ndim == 2 else img


def read_disparity_png(path: Path, scale: float) -> np.ndarray:
    """A disparity PNG whose values are ``disparity × scale`` (0 = unknown): 8-bit (also a grey-palette
    PNG, as some Middlebury files are) or 16-bit (KITTI: scale 256) → (H, W) float32 pixels, NaN = unknown."""
    img = read_stored(path)
    if img.ndim == 3:
        # OpenCV expands palette PNGs to colour: a disparity palette must be grey.
        if not (np.array_equal(img[..., 0], img[..., 1]) and np.array_equal(img[..., 1], img[..., 2])):
            raise MonobinoError(f"{path}: a colour image, not a disparity map")
        img = img[..., 0]
    d = img.astype(np.float32) / scale
    d[img == 0] = np.nan
    return d


def read_disparity_pfm(path: Path) -> np.ndarray:
    """A PFM disparity (inf or NaN = unknown; the sign is taken as is) → (H, W) float32, NaN = unknown."""
    d = read_pfm(path)
    return np.where(np.isfinite(d), d, np.nan).astype(np.float32)


def read_calibration_fields(path: Path, separator: str, required: tuple[str, ...],
                            optional: tuple[str, ...] = ()) -> dict[str, list[float]]:
    """The numbers of a ``KEY<separator> numbers`` text file (Middlebury / ETH3D ``calib.txt`` with
    ``=``, KITTI calibration with ``:``; brackets and semicolons are ignored) for the ``required``
    keys and those of the ``optional`` keys that are present.

    Raises:
        MonobinoError: the file is missing, a key is missing, or a number is malformed or not finite.
    """
    if not path.is_file():
        raise MonobinoError(f"{path}: file not found")
    fields = {}
    for line in path.read_text().splitlines():
        key, sep, value = line.partition(separator)
        if sep:
            fields[key.strip()] = value
    out = {}
    for key in required + tuple(k for k in optional if k in fields):
        if key not in fields:
            raise MonobinoError(f"{path}: missing field {key!r}")
        try:
            out[key] = [float(x) for x in fields[key].replace("[", " ").replace("]", " ").replace(";", " ").split()]
        except ValueError:
            raise MonobinoError(f"{path}: malformed number in {key!r}") from None
        if not out[key] or not np.all(np.isfinite(out[key])):
            raise MonobinoError(f"{path}: {key!r} must hold finite numbers")
    return out


def read_middlebury_calib(path: Path) -> StereoCalibration:
    """``calib.txt`` of Middlebury 2014 / ETH3D: ``cam0=[f 0 cx; 0 f cy; 0 0 1]``, ``doffs``, ``baseline``
    (mm) and ``ndisp`` (the declared search range; ETH3D writes the image width there, which
    declares none)."""
    fields = read_calibration_fields(path, "=", ("cam0", "baseline"), ("doffs", "ndisp", "width"))
    if len(fields["cam0"]) != 9:
        raise MonobinoError(f"{path}: cam0 must be a 3x3 matrix")
    ndisp = int(fields.get("ndisp", [0])[0])
    width = int(fields["width"][0]) if "width" in fields else None
    declared = ndisp if ndisp > 0 and (width is None or ndisp < width) else None
    return StereoCalibration(focal_px=fields["cam0"][0], baseline_m=fields["baseline"][0] / 1000.0,
                             doffs_px=fields.get("doffs", [0.0])[0], num_disparities=declared)
