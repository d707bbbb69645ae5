# The paper's funnel (Amateur Drawing Dataset): self-supervised ResNet-50 (2048-d), k = 100, clusters reviewed by hand
# in cluster/gallery.html (k keep, d discard, m mixed), then the image page (image_review/images.html).
# A GPU job (20,000 steps of 256 at 224 px): on a CPU the training is refused before it starts, with the time a
# measured step says it would take (embed.max_cpu_hours); on a CPU use configs/filter/uploads_cpu.yaml.
# Point input.images_dir (and input.coco_file for bbox crops) at your uploads:
#   amateur-drawings filter run configs/filter/paper.yaml --set input.images_dir=UPLOADS work_dir=runs/curate
input:
  images_dir: uploads
work_dir: runs/curate
embed:
  model: {trunk: resnet50}
  augment: {resolution_px: 224}
  moco: {enabled: true, queue_size: 65536, momentum: 0.99}
  steps: 20000
  batch_size: 256
extract: {l2_normalize: true}
cluster: {num_clusters: 100, max_points_per_centroid: 256, neighbour_clusters: 3}
# Near-duplicates by the joined signals and the calibrated rule (docs/curation.md); the
# paper's own rule is `dedup: {method: clusters, threshold: 0.5}` (Euclidean distance on these features).
dedup: {method: signals, threshold: 0.5}
cluster_review: {source: file}
