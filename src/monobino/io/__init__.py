"""Files: the capture format, images, PFM, depth PNG, point clouds, camera files, previews, HTML reports,
a calibration folder, a RealSense source, the point-cloud viewer."""
