"""Object detectors learned from groups of fragments (thesis §3.5.2, spec §8).

* :mod:`curiosa.detectors.keypoints` — keypoint matching (SIFT by default, ORB as the fast
  option; the thesis used SURF, which OpenCV's wheels do not ship), with a ratio test,
  RANSAC homography and the projected outline; many templates in parallel threads within
  a per-frame time budget.
* :mod:`curiosa.detectors.cascade` — a Viola–Jones cascade trainer (separate module).

This package imports nothing heavy on purpose: import the submodule you need.
"""
