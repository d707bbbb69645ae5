# CPU-scale run on a synthetic upload stream (filtering.upload_stream), scored against its truth:
#   amateur-drawings filter stream runs/stream3k --num 3000 --seed 0
#   amateur-drawings filter run configs/filter/stream_cpu.yaml
# A tiny trunk at 64 px on the uploaders' box crops, SimCLR (NT-Xent, in-batch negatives; set embed.moco.enabled
# for the MoCo queue); the cluster decisions come from a simulated reviewer who sees exactly the gallery members
# (truth), so the score is that of the method. About 20 min on 2 shared cores.
input:
  images_dir: runs/stream3k
  coco_file: runs/stream3k/annotations.json   # the uploaders' boxes: embed box crops, as the paper does
  truth_file: runs/stream3k/truth.json
work_dir: runs/filter_stream3k
embed:
  model: {trunk: tiny, projection_hidden_dim: 256, projection_dim: 64}
  # re-photos differ by perspective and mild crops; full-strength jitter (0.8) did not train in 300 steps
  augment: {resolution_px: 64, perspective_prob: 0.5, min_crop_scale: 0.5, color_jitter: [0.4, 0.4, 0.4, 0.1]}
  moco: {enabled: false, queue_size: 2048, momentum: 0.99}
  steps: 300
  batch_size: 64
  learning_rate: 0.1
  temperature: 0.1
  cache_long_side_px: 80
  checkpoint_every_steps: 25
  threads: 1
extract: {l2_normalize: true, batch_size: 128, shard_size: 1024, threads: 1}
cluster: {num_clusters: 30, max_points_per_centroid: 256, neighbour_clusters: 3}
dedup: {threshold: 0.5, method: clusters}
cluster_review: {source: simulated}
review: {batch_size: 200, thumbnail_px: 128}
