"""Viewers and the report: bird's-eye plots and videos, projected 3D boxes on camera frames, HTML report.

- :mod:`mtmc3d.viz.bev`: ``bev_figure`` / ``save_bev_png`` (GT vs prediction trajectories, footprints at a
  frame, cameras) and ``bev_video`` (per-frame video on map.png).
- :mod:`mtmc3d.viz.overlay`: ``draw_boxes``, ``snapshot`` (one frame as RGB) and ``render_video``.
- :mod:`mtmc3d.viz.report`: ``write_report`` (self-contained ``report.html``) and ``Section``.
- :mod:`mtmc3d.viz.plots`: bar charts (per class, metric rows, timings) and ``save_figure``.
- :mod:`mtmc3d.viz.config`: ``VizConfig`` (section ``viz``), :mod:`mtmc3d.viz.common`: id colours, corners.

Submodules are imported on use so that ``import mtmc3d.viz`` does not load matplotlib or OpenCV.
"""
