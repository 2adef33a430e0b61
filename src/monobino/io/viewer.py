"""``monobino view``: the coloured point cloud of a result and the two cameras, in the browser
(viser, an optional extra: ``pip install 'monobino[view]'``)."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from monobino.errors import MonobinoError
from monobino.io.pointcloud import read_ply
from monobino.rig import load_rig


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
    if not (result / "cloud.ply").is_file():
        raise MonobinoError(f"{result}: no cloud.ply (a folder written by monobino run)")
    points, colors = read_ply(result / "cloud.ply")
    if colors is None:
        colors = np.full(points.shape, 200, np.uint8)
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
        w, h = rig.image_size
        for name, cam, T in (("rgb", rig.rgb, np.eye(4)), ("ir", rig.ir, rig.T_rgb_from_ir)):
            server.scene.add_camera_frustum(f"/{name}", fov=2 * math.atan(h / 2 / cam.fy), aspect=w / h, scale=0.08,
                                            wxyz=SO3.from_matrix(T[:3, :3]).wxyz, position=T[:3, 3],
                                            color=(220, 60, 60) if name == "rgb" else (60, 60, 220), thickness=0.004)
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
