"""The whole chain, frame by frame: structured light, reprojection, hints, rectify, stereo.

``rgb, ir, reference → MSL (IR frame) → Z'_m in the RGB camera → d'_m hints → stereo → disparity
and depth aligned with the original RGB image``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Literal

import numpy as np

from monobino.errors import MonobinoError, check_image, check_same_size
from monobino.io.capture import Capture
from monobino.io.images import rgb_to_grey
from monobino.reproject import (MIN_DEPTH_M, depth_to_disparity, disparity_to_depth, ir_depth_to_rgb,
                                rig_disparity_range, sample_hints, sample_ir_at_rgb)
from monobino.rig import Rectification, Rig, rectification
from monobino.stereo import GuidedSGMConfig, SGBMConfig, guided_sgm_disparity, sgbm_disparity
from monobino.stereo.confidence import ConfidenceModel, confidence_features, disparity_confidence, load_confidence_model
from monobino.stereo.fill import FILL_SUFFIX, fill_holes
from monobino.stereo.start import msl_guided_sgm_disparity, network_start
from monobino.structured_light import MSLConfig, MSLResult, msl_depth, prepare_reference

MODELS_DIR = Path(__file__).parent / "models"
"""The bundled trained networks, ``NAME.pt`` (see ``MODEL_CARD.md`` there)."""
CLASSICAL_METHODS = ("msl+guided-sgm+fill", "msl+guided-sgm", "guided-sgm+fill", "guided-sgm", "sgbm+fill", "sgbm",
                     "msl")
"""The classical methods; ``msl+guided-sgm``: the structured light where it answers, guided SGM elsewhere
(:func:`monobino.stereo.start.msl_guided_sgm_disparity`); ``+fill``: holes filled along the row
(:func:`monobino.stereo.fill.fill_holes`)."""
NETWORK_METHODS = tuple(n for n in ("raft-om-g-cs", "raft-om-g", "raft-om", "raft-m", "raft-m-scratch", "raft-o",
                                    "psmnet-om-g")
                        if (MODELS_DIR / f"{n}.pt").exists())
DEFAULT_METHOD = "msl+guided-sgm+fill"
"""What ``run`` and ``demo`` use: the method that measures best on the real photograph pairs with the
projector on and off (README, "Which method"); today that is the classical fusion: structured light
where it answers, guided SGM elsewhere, holes filled (with the projector off: guided SGM, filled)."""
METHODS = (DEFAULT_METHOD,) + tuple(m for m in NETWORK_METHODS + CLASSICAL_METHODS if m != DEFAULT_METHOD)
"""Methods in order of preference: the first is the default. A path to a network checkpoint
(``*.pt``, from ``monobino train``) is accepted wherever a method name is."""


def is_network(method: str) -> bool:
    """Whether ``method`` names a bundled network or a checkpoint file."""
    return method in NETWORK_METHODS or method.endswith(".pt")


def check_method(method: str, option: str = "--method") -> None:
    """Raise a one-line error for a method that is neither known nor an existing checkpoint."""
    if method in METHODS:
        return
    if method.endswith(".pt"):
        if not Path(method).is_file():
            raise MonobinoError(f"{option}: checkpoint {method} does not exist")
        return
    raise MonobinoError(f"{option}: unknown '{method}' (choose from {', '.join(METHODS)}, or a .pt checkpoint)")


def _network(method: str, device: str):
    """(model, trained with hints, device) of a bundled network or a checkpoint file: loaded once per
    version of the file (a checkpoint rewritten by a training run is read again)."""
    path = MODELS_DIR / f"{method}.pt" if method in NETWORK_METHODS else Path(method)
    try:
        st = path.stat()
    except OSError as e:
        raise MonobinoError(f"{path}: cannot be read ({e.strerror})") from None
    return _load_network(path, device, (st.st_size, st.st_mtime_ns, st.st_ino))


@lru_cache(maxsize=8)
def _load_network(path: Path, device: str, version: tuple[int, int, int]):
    import torch

    from monobino.stereo.networks.checkpoint import model_from_checkpoint, read_checkpoint

    ckpt = read_checkpoint(path)
    dev = ("cuda" if torch.cuda.is_available() else "cpu") if device == "auto" else device
    return model_from_checkpoint(ckpt).to(dev), bool(ckpt.get("guided", True)), dev


@dataclass(frozen=True)
class PipelineConfig:
    """Every stage's settings."""

    msl: MSLConfig = field(default_factory=MSLConfig)
    """Structured light."""
    sgbm: SGBMConfig = field(default_factory=SGBMConfig)
    """Passive OpenCV SGBM."""
    sgm: GuidedSGMConfig = field(default_factory=GuidedSGMConfig)
    """Guided semi-global matching."""
    hint_fraction: float = 0.1
    """Share of the valid structured-light pixels used as hints (the paper: 10%), by guided-sgm and the
    guided networks; msl+guided-sgm (the default) is guided by all of them and ignores it."""
    hint_seed: int = 0
    """Seed of the hint sampling (as hint_fraction: guided-sgm and the guided networks only)."""
    hint_grid: int = 1
    """An evaluation setting: keep only the sampled hints on every n-th row and column; 8 reproduces the
    paper's protocol (only every 8th pixel reaches its 1/8 cost volume), to compare with its Table 2
    like for like. Guided-sgm and the guided networks only."""
    dot_repair_px: int = 5
    """``msl+guided-sgm`` (and so a network's classical start): where the frame carries the
    projector's dots, its SGM matches the right (IR) image with the detected dots painted over by a
    grey opening with a disc of this diameter, pixels (:func:`monobino.structured_light.detect.repair_dots`);
    0 = off."""
    min_depth_m: float = MIN_DEPTH_M
    """Nearest depth searched, metres: sets the stereo matchers' disparity range and the structured
    light's shift range."""
    max_depth_m: float = 0.0
    """Farthest depth a depth output (depth.png, the cloud) holds, metres; 0 = the depth of a
    one-pixel disparity (f·B / 1 px), the least a matcher resolves. The disparity map is not cut."""
    min_confidence: float = 0.85
    """``depth.png`` and the cloud keep the pixels whose confidence (the estimated chance of lying
    within 2 px of the truth, :mod:`monobino.stereo.confidence`) is at least this; 0 keeps every
    answer (``depth_dense.png`` always does)."""
    device: str = "auto"
    """Where networks run: ``auto`` (CUDA if available), ``cpu`` or ``cuda``."""
    precision: Literal["auto", "fp32", "bf16"] = "auto"
    """Networks' arithmetic: ``fp32``, ``bf16`` or ``auto`` (bfloat16 on a CPU that has it natively:
    half the time here, Bad2 within 0.03 point of float32 on the simulated test set; float32 elsewhere)."""


@dataclass(eq=False)
class DepthResult:
    """One method's output for one capture, aligned with the original RGB image.

    ``disparity``: (H, W) float32, pixels of the rectified pair, NaN = none (the dense answer, what
    benchmarks score); ``measured``: (H, W) bool, where the method answered before filling;
    ``confidence``: (H, W) float32 in [0, 1], each pixel's estimated chance of lying within 2 px of
    the truth (:func:`monobino.stereo.confidence.disparity_confidence`), 0 = no answer;
    ``depth_m``: (H, W) float32 z-depth in the RGB frame, metres, NaN = none or outside the depth
    range (:attr:`DepthStream.depth_range_m`), every answer (:meth:`trusted_depth_m`: the trusted ones);
    ``msl_depth_m``: structured-light depth moved into the RGB frame (``Z'_m``); ``msl_disparity``:
    its disparity ``d'_m`` there, pixels; ``msl_confidence``: (H, W) float32 in [0, 1], its uniqueness
    margin (:attr:`MSLResult.confidence`) there, NaN where it has no depth; ``hints``: the sparse hint disparity offered to guided
    methods (rectified grid); ``msl``: the raw structured-light result in the IR frame.
    """

    method: str
    disparity: np.ndarray
    measured: np.ndarray
    confidence: np.ndarray
    depth_m: np.ndarray
    msl_depth_m: np.ndarray
    msl_disparity: np.ndarray
    msl_confidence: np.ndarray
    hints: np.ndarray
    msl: MSLResult
    rectification: Rectification

    def trusted_depth_m(self, min_confidence: float) -> np.ndarray:
        """(H, W) float32 :attr:`depth_m` where :attr:`confidence` is at least ``min_confidence``, NaN elsewhere."""
        return np.where(self.confidence >= min_confidence, self.depth_m, np.nan).astype(np.float32)


def msl_hints(ir: np.ndarray, capture: Capture, rect: Rectification, config: MSLConfig = MSLConfig(),
              msl: MSLResult | None = None, min_depth_m: float = MIN_DEPTH_M) -> tuple[np.ndarray, np.ndarray, MSLResult]:
    """Structured light on ``ir``, moved into the rectified RGB view: ``Z'_m`` and the dense hint
    disparity ``d'_m`` (before sparsification).

    Args:
        ir: (H, W) float32 IR image in [0, 1], original IR pixels.
        capture: supplies the reference image and the rig.
        rect: the rig's rectification.
        config: structured-light settings.
        msl: a result already computed for ``ir``.
        min_depth_m: nearest depth searched, metres.

    Returns:
        ``z_rect`` (H, W) float32 metres and ``disparity`` (H, W) float32 pixels in the rectified
        left view (NaN = none), and the raw IR-frame result.
    """
    if msl is None:
        msl = msl_depth(ir, capture.reference, capture.rig, config, min_depth_m)
    z_rect = ir_depth_to_rgb(msl.depth_m, capture.rig, K_rect=rect.K, R_rect_from_rgb=rect.R_rect_from_rgb,
                             size=rect.size)
    return z_rect, depth_to_disparity(z_rect, rect.baseline_m, rect.focal_px), msl


def msl_guide(msl: MSLResult, rig: Rig, rect: Rectification) -> np.ndarray | None:
    """The structured light's guide for stereo, moved into the rectified RGB view.

    Args:
        msl: the structured-light result of the frame (IR frame).
        rig: the device.
        rect: its rectification.

    Returns:
        (H, W) float32 disparity in the rectified left view, pixels, NaN = none, of
        :attr:`MSLResult.guide_depth_m` (its depths and its weak matches); None when the result has
        no guide (projector off, too few dots).
    """
    if msl.guide_depth_m is None:
        return None
    z = ir_depth_to_rgb(msl.guide_depth_m, rig, K_rect=rect.K, R_rect_from_rgb=rect.R_rect_from_rgb, size=rect.size)
    return depth_to_disparity(z, rect.baseline_m, rect.focal_px)


def match_rectified(method: str, left: np.ndarray, right: np.ndarray, hints: np.ndarray, num_disparities: int,
                    config: PipelineConfig = PipelineConfig(), dense_hints: np.ndarray | None = None,
                    guide: np.ndarray | None = None, info: dict | None = None) -> np.ndarray:
    """Run a stereo matcher on a rectified pair.

    Args:
        method: ``msl`` (``dense_hints`` itself), ``sgbm``, ``guided-sgm``, ``msl+guided-sgm`` (each with
            or without ``+fill``), a bundled network or a checkpoint path.
        left: (H, W, 3) float32 in [0, 1], rectified left (RGB) image.
        right: (H, W) float32 in [0, 1], rectified right (IR) image.
        hints: (H, W) float32 sparse hint disparity, pixels, NaN = none; unguided methods ignore it.
        num_disparities: search range of the classical matchers (a multiple of 16).
        config: settings.
        dense_hints: (H, W) float32 dense structured-light disparity ``d'_m`` (before sampling), for
            ``msl+guided-sgm`` and networks that start from a classical estimate; None: projector off.
        guide: (H, W) float32 disparity that guides ``msl+guided-sgm``'s SGM beyond ``dense_hints``
            (:func:`msl_guide`), and so the start of a network that starts from it; None: none.
        info: a dict the matcher adds what it knows beyond the disparity to: ``cost_margin``
            ((H, W) float32, :func:`monobino.stereo.sgm.guided_sgm_disparity`) from the SGM methods.

    Returns:
        (H, W) float32 disparity, pixels, NaN = none.
    """
    if method.endswith(FILL_SUFFIX):
        return fill_holes(match_rectified(method.removesuffix(FILL_SUFFIX), left, right, hints, num_disparities, config,
                                          dense_hints, guide, info))
    if method == "msl":
        if dense_hints is None:
            return np.full(right.shape, np.nan, np.float32)
        return dense_hints
    grey = rgb_to_grey(left)
    if is_network(method):
        from monobino.stereo.networks import network_disparity

        model, guided, device = _network(method, config.device)
        hints = hints if guided else None
        start, start_valid = network_start(model.config, grey, right, num_disparities, dense_hints, hints, config.sgm,
                                           guide, config.dot_repair_px, config.sgbm)
        from monobino.stereo.networks.infer import use_bf16

        return network_disparity(model, left, right, hints, device, start, start_valid,
                                 use_bf16(config.precision, device))
    if method == "sgbm":
        return sgbm_disparity(grey, right, num_disparities, config.sgbm)
    if method == "guided-sgm":
        disp, margin = guided_sgm_disparity(grey, right, num_disparities, hints, config.sgm, return_margin=True)
    elif method == "msl+guided-sgm":
        disp, margin = msl_guided_sgm_disparity(grey, right, num_disparities, dense_hints, hints, config.sgm,
                                                guide=guide, dot_repair_px=config.dot_repair_px, return_margin=True)
    else:
        raise MonobinoError(f"--method: '{method}' is not a stereo matcher")
    if info is not None:
        info["cost_margin"] = margin
    return disp


def match_measured(method: str, left: np.ndarray, right: np.ndarray, hints: np.ndarray, num_disparities: int,
                   config: PipelineConfig = PipelineConfig(), dense_hints: np.ndarray | None = None,
                   guide: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """:func:`match_rectified` with what the confidence needs: the disparity, where the matcher itself
    answered (before any filling; a network answers everywhere) and SGM's cost margin (None for
    the other matchers). Arguments as :func:`match_rectified`."""
    info: dict = {}
    raw = match_rectified(method.removesuffix(FILL_SUFFIX), left, right, hints, num_disparities, config, dense_hints,
                          guide, info)
    measured = np.isfinite(raw)
    return (fill_holes(raw) if method.endswith(FILL_SUFFIX) else raw), measured, info.get("cost_margin")


def rectified_confidence(method: str, disparity: np.ndarray, measured: np.ndarray, left: np.ndarray,
                         dense_hints: np.ndarray | None = None, msl_margin: np.ndarray | None = None,
                         cost_margin: np.ndarray | None = None, model: ConfidenceModel | None = None) -> np.ndarray:
    """(H, W) float32 in [0, 1], the confidence of a :func:`match_measured` answer on a rectified pair
    (:func:`monobino.stereo.confidence.disparity_confidence`), in the 256 levels of ``confidence.png``.
    ``left``: (H, W, 3) the rectified left image; ``msl_margin``: the structured light's uniqueness
    margin where ``dense_hints`` has a disparity (None: 1)."""
    conf = disparity_confidence(method, disparity, measured, dense_hints, msl_margin, rgb_to_grey(left), cost_margin,
                                model)
    return np.rint(conf * 255) / np.float32(255)


class DepthStream:
    """Frames of one device, one after another (a camera loop, or a folder of captures of one rig).

    Everything that does not change between frames is made once, when the stream is built: the
    rectification maps, the prepared reference image (binarised, laid out, rectified with the
    projector), the disparity range and the loaded network. :meth:`process` then turns an
    (RGB, IR) pair into a :class:`DepthResult`, and leaves the time of each stage in
    :attr:`timings` (seconds). :attr:`depth_range_m` is (nearest, farthest) depth a depth output
    holds, metres: the depths of the largest disparity searched and of ``max_depth_m`` (or one pixel).

    Args:
        rig: the device.
        reference: (H, W) float32 in [0, 1], its reference image.
        method: one of :data:`METHODS` or a network checkpoint path.
        config: settings.
        confidence_model: the confidence's weights; None: the bundled ones
            (:func:`monobino.stereo.confidence.load_confidence_model`).
    """

    def __init__(self, rig: Rig, reference: np.ndarray, method: str = DEFAULT_METHOD,
                 config: PipelineConfig = PipelineConfig(), confidence_model: ConfidenceModel | None = None):
        check_method(method)
        check_image(reference, "H W", name="reference")
        w, h = rig.ir.size
        check_same_size((h, w), reference.shape, "the IR camera (rig)", "reference")
        self.rig, self.reference, self.method, self.config = rig, reference, method, config
        if not 0 <= config.min_confidence <= 1:
            raise MonobinoError(f"--pipeline.min-confidence: must be in [0, 1], got {config.min_confidence}")
        self.confidence_model = confidence_model or load_confidence_model()
        self.rect = rectification(rig)
        self.num_disparities = rig_disparity_range(self.rect, config.min_depth_m)
        if config.max_depth_m < 0 or not np.isfinite(config.max_depth_m):
            raise MonobinoError(f"--pipeline.max-depth-m: must be >= 0 (0 = automatic), got {config.max_depth_m}")
        fb = self.rect.baseline_m * self.rect.focal_px
        # Depths outputs may hold: from the largest disparity searched to the smallest resolved.
        self.depth_range_m = (fb / self.num_disparities, config.max_depth_m or fb / 1.0)
        self.prepared = prepare_reference(reference, rig, config.msl, config.min_depth_m)
        base = method.removesuffix(FILL_SUFFIX)
        # The structured light's weak-match guide is made only for a method that uses it: the
        # classical fusion and a network that starts from it.
        self.uses_guide = base.startswith("msl+")
        if is_network(base):
            model = _network(base, config.device)[0]
            self.uses_guide = model.config.start == "classical"
        self.timings: dict[str, float] = {}
        self.record_features = False
        """Keep the last frame's confidence features in :attr:`last_features` (``features, source,
        disparity`` on the rectified grid, :func:`monobino.stereo.confidence.confidence_features`),
        for fitting the confidence."""
        self.last_features: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def process(self, rgb: np.ndarray, ir: np.ndarray, msl: MSLResult | None = None,
                hints: np.ndarray | None = None) -> DepthResult:
        """Depth for one frame.

        Args:
            rgb: (H, W, 3) float32 in [0, 1], the RGB image.
            ir: (H, W) float32 in [0, 1], the IR image (projector on, or off for a passive pair).
            msl: a structured-light result already computed for ``ir`` (with its weak-match guide,
                :func:`msl_depth`'s default, where the method is the fusion or starts from it).
            hints: (H, W) float32 hint disparity in the rectified left view, pixels, NaN = none, to
                use instead of the structured light's (e.g. sparse GT samples, the paper's Table 1).
        """
        check_image(rgb, "H W 3", name="rgb")
        check_image(ir, "H W", name="ir")
        w, h = self.rig.rgb.size
        check_same_size((h, w), rgb.shape, "the RGB camera (rig)", "rgb")
        check_same_size(self.reference.shape, ir.shape, "reference", "ir")
        cfg, rect, rig = self.config, self.rect, self.rig
        self.timings = {}
        clock = time.perf_counter()

        def lap(stage: str) -> None:
            nonlocal clock
            now = time.perf_counter()
            self.timings[stage] = now - clock
            clock = now

        if msl is None:
            msl = msl_depth(ir, self.reference, rig, cfg.msl, cfg.min_depth_m, self.prepared, self.uses_guide)
        lap("structured light")
        capture = Capture(rgb, ir, self.reference, rig)
        z_rect, hint_dense, msl = msl_hints(ir, capture, rect, cfg.msl, msl, cfg.min_depth_m)
        if hints is None:
            hints = sample_hints(hint_dense, cfg.hint_fraction, cfg.hint_seed, cfg.hint_grid)
        lap("reprojection and hints")
        left, right = rect.rectify_rgb(rgb), rect.rectify_ir(ir)
        lap("rectify")
        guide = msl_guide(msl, rig, rect) if self.uses_guide else None
        raw, measured, cost_margin = match_measured(self.method, left, right, hints, self.num_disparities, cfg,
                                                    hint_dense, guide)
        disp_rect = rect.drop_unseen(raw)
        measured &= np.isfinite(disp_rect)
        lap("matcher")
        depth_rect = disparity_to_depth(disp_rect, rect.baseline_m, rect.focal_px)
        depth_m = rect.depth_to_original_rgb(depth_rect)
        lo, hi = self.depth_range_m
        depth_m[~((depth_m >= lo) & (depth_m <= hi))] = np.nan
        disparity = rect.to_original_rgb(disp_rect)
        msl_depth_m = rect.depth_to_original_rgb(z_rect)
        msl_disparity = rect.to_original_rgb(hint_dense)
        lap("back to the RGB image")
        # The confidence is found on the rectified grid, whose rows the fill followed.
        msl_confidence = sample_ir_at_rgb(msl.confidence, msl_depth_m, rig)
        inputs = (disp_rect, measured, hint_dense, rect.rectify_rgb_map(msl_confidence), rgb_to_grey(left), cost_margin)
        if self.record_features:
            self.last_features = (*confidence_features(*inputs), disp_rect)
        conf_rect = self.confidence_model.predict(self.method, *inputs)
        confidence = np.nan_to_num(rect.to_original_rgb(conf_rect), nan=0.0)
        confidence[~np.isfinite(depth_m)] = 0.0
        confidence = np.rint(confidence * 255) / np.float32(255)  # the 256 levels of confidence.png
        measured = rect.to_original_rgb(measured.astype(np.float32)) > 0.5
        lap("confidence")
        return DepthResult(method=self.method, disparity=disparity, measured=measured, confidence=confidence,
                           depth_m=depth_m, msl_depth_m=msl_depth_m, msl_disparity=msl_disparity,
                           msl_confidence=msl_confidence, hints=hints,
                           msl=msl, rectification=rect)


def run_pipeline(capture: Capture, method: str = DEFAULT_METHOD, config: PipelineConfig = PipelineConfig(),
                 projector: str = "on", msl: MSLResult | None = None, hints: np.ndarray | None = None) -> DepthResult:
    """Run ``method`` on ``capture`` (a :class:`DepthStream` of one frame; what a stream prepares
    once is cached, so calling this frame after frame costs little more).

    Args:
        capture: the frame.
        method: one of :data:`METHODS` or a network checkpoint path.
        config: settings.
        projector: ``"on"`` uses ``ir.png``; ``"off"`` uses ``ir_off.png`` (passive pair; the
            structured light then finds little or nothing and the guided method falls back to
            plain stereo).
        msl: a structured-light result already computed for this capture and projector state.
        hints: (H, W) float32 hint disparity in the rectified left view, pixels, NaN = none, to use
            instead of the structured light's (e.g. sparse GT samples, the paper's Table 1).
    """
    check_method(method)
    if projector not in ("on", "off"):
        raise ValueError(f"projector: 'on' or 'off', got {projector!r}")
    ir = capture.ir
    if projector == "off":
        if capture.ir_off is None:
            raise MonobinoError(f"{capture.name or 'capture'}: no ir_off.png (projector off) in this capture")
        ir = capture.ir_off
    return DepthStream(capture.rig, capture.reference, method, config).process(capture.rgb, ir, msl, hints)
