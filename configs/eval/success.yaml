# Animation-success criteria (eval.criteria.SuccessCriteria): the paper's Section 5 failure definitions as
# thresholds. Distances are fractions of the figure size, sqrt(ground-truth mask area) in pixels.
# Override on the command line, e.g. `amateur-drawings eval segmentation ... --set segmentation.min_iou=0.8`.
detection:
  min_score: 0.5                     # detections scoring below this are dropped (eval success)
  on_figure_min_fraction: 0.5        # a box with less of its area inside the GT box is a false detection
  cut_off_tolerance_fraction: 0.005  # cuts_off_figure: GT mask pixels outside the box beyond this fraction
  extension_tolerance_fraction: 0.1  # includes_other_marks: a side beyond the GT box by this much of its width/height
segmentation:
  min_iou: 0.85                      # not_tight below this mask IoU ...
  min_boundary_f: 0.6                # ... or below this boundary F-score
  boundary_tolerance_fraction: 0.02  # boundary F-score match distance
  edge_band_fraction: 0.015          # disagreement this close to the GT outline is ignored (ink is ambiguous)
  background_max_fraction: 0.03      # includes_background: predicted pixels off the figure, fraction of GT area
  missing_max_fraction: 0.03         # missing_parts: GT pixels missed, fraction of GT area ...
  missing_joint_tolerance_fraction: 0.03  # ... or a labelled joint this far from the predicted mask
  hole_min_fraction: 0.0005          # interior_holes: enclosed hole on the figure larger than this fraction of GT area
  component_min_fraction: 0.0005     # multiple_polygons: components larger than this count (0 = every speck)
  fused_min_gap_fraction: 0.03       # fused_limbs: GT background gap between wrist/elbow-hip, knees, ankles this long ...
  fused_fill_fraction: 0.8           # ... that the prediction covers this much of
pose:
  max_distance_fraction: 0.1         # <joint>_off: farther than this from the GT joint ...
  off_mask_tolerance_fraction: 0.03  # ... or farther than this from the GT mask
  min_score: 0.0                     # joints with visibility/score at or below this are missing
  joints: [nose, left_shoulder, right_shoulder, left_elbow, right_elbow, left_wrist, right_wrist,
           left_hip, right_hip, left_knee, right_knee, left_ankle, right_ankle]
image_processing:                    # the image-processing baseline (amateur_drawings.segment.image_processing.SegmentationParams)
  resize_width_px: 400               # the paper resizes each crop to 400 px wide; the reference code does not, and its
                                     # fixed-size kernels then swallow the background of small crops
