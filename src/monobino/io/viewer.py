"""``monobino view``: the coloured point cloud of a result and the two cameras, in the browser
(viser, an optional extra: ``pip install 'monobino[view]'``)."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from monobino.errors import MonobinoError
from monobino.io.camera_info import read_camera_info
from monobino.io.images import read_depth_png
from monobino.io.pointcloud import depth_to_points, read_ply
from monobino.io.preview import colorize
from monobino.rig import load_rig


def result_cloud(result: Path) -> tuple[np.ndarray, np.ndarray]:
    """The coloured points of a ``monobino run`` folder: its ``cloud.ply``, or (a ``--outputs depth``
    result) ``depth.png`` back-projected through the camera of its grid (``camera_info.yaml``, else
    the RGB camera of ``rig.yaml``), coloured by depth.

    Returns:
        (N, 3) float32 metres in the RGB camera frame, (N, 3) uint8 colours.

    Raises:
        MonobinoError: the folder holds neither a cloud nor a depth map with its camera.
    """
    if (result / "cloud.ply").is_file():
        points, colors = read_ply(result / "cloud.ply")
        return points, np.full(points.shape, 200, np.uint8) if colors is None else colors
    if not (result / "depth.png").is_file() or not ((result / "camera_info.yaml").is_file()
                                                     or (result / "rig.yaml").is_file()):
        raise MonobinoError(f"{result}: no cloud.ply, nor depth.png with rig.yaml (a folder written by monobino run)")
    camera = (read_camera_info(result / "camera_info.yaml") if (result / "camera_info.yaml").is_file()
              else load_rig(result / "rig.yaml").rgb)
    depth = read_depth_png(result / "depth.png", camera.size, "its camera's image size")
    points, _ = depth_to_points(depth, camera)
    z = points[:, 2]
    lo, hi = (np.percentile(z, [2, 98]) if len(z) else (0.0, 1.0))
    colors = np.rint(colorize(z[:, None], lo, max(hi, lo + 1e-6))[:, 0] * 255).astype(np.uint8)
    return points, colors


def view_result(result: Path, host: str = "127.0.0.1", port: int = 8080, seconds: float | None = None,
                max_points: int = 500_000) -> None:
    """Serve ``result/cloud.ply`` (metres, RGB camera frame: x right, y down, z forward) and the
    RGB and IR camera frusta from ``result/rig.yaml`` at ``http://host:port`` until interrupted (or
    for ``seconds``).

    Raises:
        MonobinoError: the extra is not installed, or the folder is not a result of ``monobino run``.
    """
    try:
        import viser
        from viser.transforms import SO3
    except ImportError:
        raise MonobinoError("view: the 3-D viewer is an optional extra: pip install 'monobino[view]' (viser)") from None
    result = Path(result)
    points, colors = result_cloud(result)
    if len(points) > max_points:  # keep the browser responsive: an even subsample
        keep = np.linspace(0, len(points) - 1, max_points).astype(int)
        points, colors = points[keep], colors[keep]
    server = viser.ViserServer(host=host, port=port, verbose=False)
    # Camera frame: y down, z forward. Start the view just behind the RGB camera, looking into the scene.
    server.scene.set_up_direction("-y")
    centre = np.median(points, axis=0) if len(points) else np.array([0.0, 0.0, 2.0])
    server.initial_camera.position = (0.0, -0.3, -0.8)
    server.initial_camera.look_at = tuple(float(c) for c in centre)
    server.initial_camera.up = (0.0, -1.0, 0.0)
    server.scene.add_point_cloud("/cloud", points=points, colors=colors, point_size=0.004, point_shape="circle")
    if (result / "rig.yaml").is_file():
        rig = load_rig(result / "rig.yaml")
        for name, cam, T in (("rgb", rig.rgb, np.eye(4)), ("ir", rig.ir, rig.T_rgb_from_ir)):
            w, h = cam.size  # each camera at its own size
            server.scene.add_camera_frustum(f"/{name}", fov=2 * math.atan(h / 2 / cam.fy), aspect=w / h, scale=0.08,
                                            wxyz=SO3.from_matrix(T[:3, :3]).wxyz, position=T[:3, 3],
                                            color=(220, 60, 60) if name == "rgb" else (60, 60, 220), thickness=0.004)
    server.on_client_connect(lambda client: print(f"a browser connected: sent it {len(points)} points", flush=True))
    # viser moves to the next free port when the one asked for is taken: name the one it serves.
    served = server.get_port()
    moved = f" (port {port} was taken)" if served != port else ""
    print(f"viewing {result} ({len(points)} points) at http://{host}:{served}{moved} (Ctrl-C to stop)", flush=True)
    try:
        end = None if seconds is None else time.monotonic() + seconds
        while end is None or time.monotonic() < end:
            time.sleep(0.2)
    finally:
        server.stop()
