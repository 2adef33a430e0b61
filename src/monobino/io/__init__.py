"""Files: the capture format, images, PFM, depth PNG, point clouds, previews, atomic writes."""
